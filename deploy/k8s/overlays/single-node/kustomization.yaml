# A small site: one streaming replica, jobs on one pod with an SQLite queue (no PostgreSQL),
# plaintext gRPC with tokens (inside a network that encrypts). The Secret mixmatch-tokens is
# made outside the manifests (deploy/README.md).
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - ../../base
components:
  - ../../components/jobs-sqlite
images:
  - name: mixmatch
    newName: localhost/mixmatch  # what scripts/build-image.sh builds; load it into the node
    newTag: dev
patches:
  - target:
      kind: Deployment
      name: mixmatch-server
    patch: |-
      - op: replace
        path: /spec/replicas
        value: 1
  - target:
      kind: HorizontalPodAutoscaler
      name: mixmatch-server
    patch: |-
      - op: replace
        path: /spec/minReplicas
        value: 1
      - op: replace
        path: /spec/maxReplicas
        value: 1
  - target:
      kind: PodDisruptionBudget
      name: mixmatch-server
    patch: |-
      $patch: delete
      apiVersion: policy/v1
      kind: PodDisruptionBudget
      metadata:
        name: mixmatch-server
