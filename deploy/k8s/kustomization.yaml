# granrheo on Kubernetes: `kubectl apply -k deploy/k8s` after creating the two Secrets and
# building the image (docs/deploy.md "Kubernetes").
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
labels:
  - pairs:
      app.kubernetes.io/part-of: granrheo
resources:
  - server.yaml
  - workers.yaml
