# The augmentation jobs without PostgreSQL: base's jobs Deployment and its PDB give way to one
# StatefulSet pod holding the SQLite queue on a volume claim (same Service, same name).
apiVersion: kustomize.config.k8s.io/v1alpha1
kind: Component
labels:
  - pairs:
      app.kubernetes.io/part-of: mixmatch
    includeSelectors: false
    includeTemplates: true
resources:
  - jobs-statefulset.yaml
patches:
  - patch: |-
      $patch: delete
      apiVersion: apps/v1
      kind: Deployment
      metadata:
        name: mixmatch-jobs
  - patch: |-
      $patch: delete
      apiVersion: policy/v1
      kind: PodDisruptionBudget
      metadata:
        name: mixmatch-jobs
