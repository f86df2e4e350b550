- op: add
  path: /spec/template/spec/containers/0/args/-
  value: --tls-cert=/etc/mixmatch/tls/tls.crt
- op: add
  path: /spec/template/spec/containers/0/args/-
  value: --tls-key=/etc/mixmatch/tls/tls.key
- op: add
  path: /spec/template/spec/volumes/-
  value:
    name: tls
    secret:
      secretName: mixmatch-tls
      defaultMode: 0440
- op: add
  path: /spec/template/spec/containers/0/volumeMounts/-
  value:
    name: tls
    mountPath: /etc/mixmatch/tls
    readOnly: true
- op: replace
  path: /spec/template/spec/containers/0/startupProbe
  value:
    exec:
      command: [/usr/local/bin/mixmatch, --server, "localhost:50051", --tls-ca,
                /etc/mixmatch/tls/ca.crt, --retries, "1", --timeout, 2s, health]
    periodSeconds: 2
    timeoutSeconds: 3
    failureThreshold: 60
- op: replace
  path: /spec/template/spec/containers/0/readinessProbe
  value:
    exec:
      command: [/usr/local/bin/mixmatch, --server, "localhost:50051", --tls-ca,
                /etc/mixmatch/tls/ca.crt, --retries, "1", --timeout, 2s, health]
    periodSeconds: 5
    timeoutSeconds: 3
    failureThreshold: 1
- op: replace
  path: /spec/template/spec/containers/0/livenessProbe
  value:
    exec:
      command: [/usr/local/bin/mixmatch, --server, "localhost:50051", --tls-ca,
                /etc/mixmatch/tls/ca.crt, --retries, "1", --timeout, 2s, health]
    periodSeconds: 10
    timeoutSeconds: 3
    failureThreshold: 3
