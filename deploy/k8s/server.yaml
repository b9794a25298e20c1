# The server: exactly one replica, because one process owns the SQLite file; the file lives on
# a PersistentVolumeClaim so that sweeps survive restarts and rescheduling.
#
# Requires the Secrets (docs/deploy.md "Kubernetes"):
#   granrheo-tokens  keys client.token, worker.token
#   granrheo-tls     keys tls.crt, tls.key (valid for granrheo-server.<namespace>.svc), ca.crt
apiVersion: v1
kind: Service
metadata:
  name: granrheo-server
  labels:
    app.kubernetes.io/name: granrheo-server
spec:
  selector:
    app.kubernetes.io/name: granrheo-server
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: granrheo-server
  labels:
    app.kubernetes.io/name: granrheo-server
spec:
  replicas: 1
  serviceName: granrheo-server
  selector:
    matchLabels:
      app.kubernetes.io/name: granrheo-server
  template:
    metadata:
      labels:
        app.kubernetes.io/name: granrheo-server
    spec:
      # SIGTERM is a graceful shutdown: streams end and in-flight writes commit.
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: server
          image: granrheo:0.1.0
          imagePullPolicy: IfNotPresent
          command:
            - granrheo-server
            - --db=/var/lib/granrheo/granrheo.db
            - --listen=0.0.0.0:50051
            - --client-token-file=/etc/granrheo/tokens/client.token
            - --worker-token-file=/etc/granrheo/tokens/worker.token
            - --tls-cert=/etc/granrheo/tls/tls.crt
            - --tls-key=/etc/granrheo/tls/tls.key
          ports:
            - name: grpc
              containerPort: 50051
          readinessProbe:
            tcpSocket:
              port: grpc
            periodSeconds: 5
          livenessProbe:
            tcpSocket:
              port: grpc
            periodSeconds: 20
          resources:
            requests:
              cpu: 500m
              memory: 256Mi
            limits:
              memory: 2Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: data
              mountPath: /var/lib/granrheo
            - name: tokens
              mountPath: /etc/granrheo/tokens
              readOnly: true
            - name: tls
              mountPath: /etc/granrheo/tls
              readOnly: true
      volumes:
        - name: tokens
          secret:
            secretName: granrheo-tokens
            defaultMode: 0400
        - name: tls
          secret:
            secretName: granrheo-tls
            defaultMode: 0400
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 2Gi
