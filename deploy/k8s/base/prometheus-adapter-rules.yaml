# Not part of the kustomization: the rule that prometheus-adapter (the custom metrics API the
# HorizontalPodAutoscaler reads) needs for mixmatch_active_sessions per pod, with Prometheus
# scraping the pods by their prometheus.io annotations (deploy/monitoring/prometheus.yml's
# kubernetes_sd job labels them with namespace and pod). Merge it into the adapter's config.
rules:
  - seriesQuery: 'mixmatch_active_sessions{namespace!="",pod!=""}'
    resources:
      overrides:
        namespace: {resource: namespace}
        pod: {resource: pod}
    name:
      as: mixmatch_active_sessions
    metricsQuery: 'sum(<<.Series>>{<<.LabelMatchers>>}) by (<<.GroupBy>>)'
