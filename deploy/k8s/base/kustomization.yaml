# mixmatch on Kubernetes: the streaming replicas (Deployment, headless Service, PDB, HPA) and
# the augmentation jobs (one StatefulSet: the job queue is an SQLite file, so one replica owns
# it). deploy/README.md says how to use it; overlays/example shows what a site sets.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
labels:
  - pairs:
      app.kubernetes.io/part-of: mixmatch
    includeSelectors: false
    includeTemplates: true
resources:
  - server-deployment.yaml
  - server-service.yaml
  - server-pdb.yaml
  - server-hpa.yaml
  - jobs-statefulset.yaml
  - jobs-service.yaml
