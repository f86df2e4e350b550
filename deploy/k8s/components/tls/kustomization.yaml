# TLS for both workloads from the Secret mixmatch-tls (a kubernetes.io/tls Secret, e.g. from
# cert-manager, with ca.crt): the servers get --tls-cert/--tls-key, and the probes change from
# kubelet's gRPC probe (plaintext only) to the image's CLI speaking TLS to localhost, so the
# certificate must name localhost besides the Service's DNS names.
apiVersion: kustomize.config.k8s.io/v1alpha1
kind: Component
patches:
  - target:
      kind: Deployment|StatefulSet
      labelSelector: app.kubernetes.io/part-of=mixmatch
    path: tls-patch.yaml
