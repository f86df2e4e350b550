# An example site: its namespace and registry, TLS on, more models and the SBU data from
# volumes of its own. Copy this folder and change what differs. The Secrets are made outside
# the manifests (deploy/README.md):
#   kubectl -n mixmatch create secret generic mixmatch-tokens --from-file=tokens.txt
#   kubectl -n mixmatch create secret generic mixmatch-tls --from-file=tls.crt \
#       --from-file=tls.key --from-file=ca.crt
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: mixmatch
resources:
  - namespace.yaml
  - ../../base
components:
  - ../../components/tls
images:
  - name: mixmatch
    newName: registry.example.com/mixmatch
    newTag: "2026.12"
patches:
  - path: volumes-patch.yaml
  # The site's models instead of the image's bundled default (the first argument is --models).
  - target:
      kind: Deployment
      name: mixmatch-server
    patch: |-
      - op: replace
        path: /spec/template/spec/containers/0/args/0
        value: --models=/models
