# Prometheus scrape configuration for mixmatch on Kubernetes (deploy/k8s): every pod that
# carries the prometheus.io/scrape, /port and /path annotations, labelled with its namespace
# and pod (the labels deploy/k8s/base/prometheus-adapter-rules.yaml maps to the autoscaler's
# pods). The rules are those of the one-machine configuration (prometheus.yml). Debian's
# promtool is built without Kubernetes discovery and cannot check this file; tests/deploy/
# k8s_test.py checks that the annotations and labels it keeps are the pods' own.
global:
  scrape_interval: 15s
  evaluation_interval: 15s

rule_files:
  - mixmatch.rules.yml

scrape_configs:
  - job_name: mixmatch
    kubernetes_sd_configs:
      - role: pod
    relabel_configs:
      - source_labels: [__meta_kubernetes_pod_annotation_prometheus_io_scrape]
        action: keep
        regex: "true"
      - source_labels: [__meta_kubernetes_pod_label_app_kubernetes_io_part_of]
        action: keep
        regex: mixmatch
      - source_labels: [__meta_kubernetes_pod_annotation_prometheus_io_path]
        action: replace
        target_label: __metrics_path__
        regex: (.+)
      - source_labels: [__address__, __meta_kubernetes_pod_annotation_prometheus_io_port]
        action: replace
        regex: ([^:]+)(?::\d+)?;(\d+)
        replacement: $1:$2
        target_label: __address__
      - source_labels: [__meta_kubernetes_namespace]
        target_label: namespace
      - source_labels: [__meta_kubernetes_pod_name]
        target_label: pod
      - source_labels: [__meta_kubernetes_pod_label_app_kubernetes_io_name]
        target_label: app
