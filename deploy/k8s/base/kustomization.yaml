# mixmatch on Kubernetes: the streaming replicas (Deployment, headless Service, PDB, HPA) and
# the augmentation job replicas (Deployment, Service, PDB) sharing a job queue in PostgreSQL.
# deploy/README.md says how to use it; overlays/example shows what a site sets;
# components/jobs-sqlite swaps the jobs for one pod with an SQLite queue.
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
  - jobs-deployment.yaml
  - jobs-pdb.yaml
  - jobs-service.yaml
