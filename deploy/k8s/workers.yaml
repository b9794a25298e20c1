# The workers: a Deployment whose replicas scale the sweep (`kubectl scale
# deployment/granrheo-worker --replicas=20`). Each pod runs one job per requested CPU; on
# SIGTERM (scale-down, eviction) it checkpoints its jobs and hands them back to the queue.
#
# Requires the Secrets granrheo-tokens (key worker.token) and granrheo-tls (key ca.crt); only
# those two keys are mounted here.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: granrheo-worker
  labels:
    app.kubernetes.io/name: granrheo-worker
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: granrheo-worker
  template:
    metadata:
      labels:
        app.kubernetes.io/name: granrheo-worker
    spec:
      # Time to upload a checkpoint and release the lease before the pod is killed.
      terminationGracePeriodSeconds: 120
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: worker
          image: granrheo:0.1.0
          imagePullPolicy: IfNotPresent
          command:
            - granrheo-worker
            - --server=granrheo-server:50051
            - --token-file=/etc/granrheo/tokens/worker.token
            - --tls-ca=/etc/granrheo/tls/ca.crt
            - --jobs=1
          resources:
            requests:
              cpu: "1"
              memory: 256Mi
            limits:
              cpu: "1"
              memory: 1Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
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
            items:
              - key: worker.token
                path: worker.token
        - name: tls
          secret:
            secretName: granrheo-tls
            defaultMode: 0400
            items:
              - key: ca.crt
                path: ca.crt
