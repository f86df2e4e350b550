# Prometheus scrape configuration for mixmatch-server (--metrics-port, default 9464, on
# loopback unless --metrics-host says otherwise), one machine. On Kubernetes:
# prometheus-kubernetes.yml (the pods' scrape annotations); the rules are the same.
global:
  scrape_interval: 15s
  evaluation_interval: 15s

rule_files:
  - mixmatch.rules.yml

scrape_configs:
  - job_name: mixmatch
    metrics_path: /metrics
    static_configs:
      - targets: ["127.0.0.1:9464"]
