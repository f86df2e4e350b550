# promtool test rules: each alert of ../mixmatch.rules.yml fires on the series that should fire
# it, and stays silent on a healthy server. Run: promtool test rules tests/mixmatch.rules.test.yml
rule_files:
  - ../mixmatch.rules.yml
evaluation_interval: 1m

tests:
  # Healthy: 100 answers/s, all within 5 ms; steps of 10 ms; 10 of 1024 sessions.
  - interval: 1m
    input_series:
      - series: 'mixmatch_frames_out_total{instance="a"}'
        values: '0+6000x30'
      - series: 'mixmatch_frame_latency_seconds_bucket{instance="a",le="0.005"}'
        values: '0+6000x30'
      - series: 'mixmatch_frame_latency_seconds_bucket{instance="a",le="0.0111"}'
        values: '0+6000x30'
      - series: 'mixmatch_frame_latency_seconds_bucket{instance="a",le="+Inf"}'
        values: '0+6000x30'
      - series: 'mixmatch_frame_latency_seconds_count{instance="a"}'
        values: '0+6000x30'
      - series: 'mixmatch_step_duration_seconds_bucket{instance="a",le="0.01"}'
        values: '0+900x30'
      - series: 'mixmatch_step_duration_seconds_bucket{instance="a",le="+Inf"}'
        values: '0+900x30'
      - series: 'mixmatch_frames_dropped_total{instance="a"}'
        values: '0x30'
      - series: 'mixmatch_active_sessions{instance="a"}'
        values: '10x30'
      - series: 'mixmatch_session_limit{instance="a"}'
        values: '1024x30'
      - series: 'mixmatch_model_load_ok{instance="a",model="sbu-online",version="2"}'
        values: '1x30'
      - series: 'mixmatch_jobs_finished_total{instance="a",state="failed"}'
        values: '0x30'
      - series: 'mixmatch_generate_rejected_total{instance="a"}'
        values: '0x30'
    promql_expr_test:
      - expr: mixmatch:frames_out:rate5m
        eval_time: 20m
        exp_samples:
          - labels: 'mixmatch:frames_out:rate5m{instance="a"}'
            value: 100
      - expr: mixmatch:frames_over_budget:ratio5m
        eval_time: 20m
        exp_samples:
          - labels: 'mixmatch:frames_over_budget:ratio5m{instance="a"}'
            value: 0
      - expr: mixmatch:sessions:utilisation
        eval_time: 20m
        exp_samples:
          - labels: 'mixmatch:sessions:utilisation{instance="a"}'
            value: 0.009765625
    alert_rule_test:
      - {eval_time: 25m, alertname: MixmatchFrameLatencyOverBudget}
      - {eval_time: 25m, alertname: MixmatchFramesDropped}
      - {eval_time: 25m, alertname: MixmatchSessionsNearLimit}
      - {eval_time: 25m, alertname: MixmatchStepSlow}
      - {eval_time: 25m, alertname: MixmatchJobsFailing}
      - {eval_time: 25m, alertname: MixmatchModelLoadFailed}
      - {eval_time: 25m, alertname: MixmatchGenerateRejected}

  # Overloaded: half the answers later than 11.1 ms (p99 in the 15..25 ms bucket), steps of
  # 50 ms, 950 of 1000 sessions, answers dropped, a model version that failed, a failed job,
  # Generate calls refused.
  - interval: 1m
    input_series:
      - series: 'mixmatch_frames_out_total{instance="b"}'
        values: '0+6000x30'
      - series: 'mixmatch_frame_latency_seconds_bucket{instance="b",le="0.0111"}'
        values: '0+3000x30'
      - series: 'mixmatch_frame_latency_seconds_bucket{instance="b",le="0.025"}'
        values: '0+6000x30'
      - series: 'mixmatch_frame_latency_seconds_bucket{instance="b",le="+Inf"}'
        values: '0+6000x30'
      - series: 'mixmatch_frame_latency_seconds_count{instance="b"}'
        values: '0+6000x30'
      - series: 'mixmatch_step_duration_seconds_bucket{instance="b",le="0.025"}'
        values: '0x30'
      - series: 'mixmatch_step_duration_seconds_bucket{instance="b",le="0.05"}'
        values: '0+900x30'
      - series: 'mixmatch_step_duration_seconds_bucket{instance="b",le="+Inf"}'
        values: '0+900x30'
      - series: 'mixmatch_frames_dropped_total{instance="b"}'
        values: '0+60x30'
      - series: 'mixmatch_active_sessions{instance="b"}'
        values: '950x30'
      - series: 'mixmatch_session_limit{instance="b"}'
        values: '1000x30'
      - series: 'mixmatch_model_load_ok{instance="b",model="sbu-online",version="3"}'
        values: '0x30'
      - series: 'mixmatch_jobs_finished_total{instance="b",state="failed"}'
        values: '0x10 1x20'
      - series: 'mixmatch_generate_rejected_total{instance="b"}'
        values: '0+30x30'
    promql_expr_test:
      - expr: mixmatch:frames_over_budget:ratio5m
        eval_time: 20m
        exp_samples:
          - labels: 'mixmatch:frames_over_budget:ratio5m{instance="b"}'
            value: 0.5
    alert_rule_test:
      - eval_time: 25m
        alertname: MixmatchFrameLatencyOverBudget
        exp_alerts:
          - exp_labels: {severity: page, instance: b}
            exp_annotations:
              summary: "mixmatch p99 answer latency 24.72ms > 11.1 ms on b"
              runbook: "deploy/README.md#alerts: the step is slow or the host is overloaded; see MixmatchStepSlow and the batch size"
      - eval_time: 25m
        alertname: MixmatchFramesDropped
        exp_alerts:
          - exp_labels: {severity: ticket, instance: b}
            exp_annotations:
              summary: "mixmatch drops 1 answers/s on b"
              runbook: "deploy/README.md#alerts: slow clients or a saturated network"
      - eval_time: 25m
        alertname: MixmatchSessionsNearLimit
        exp_alerts:
          - exp_labels: {severity: page, instance: b}
            exp_annotations:
              summary: "mixmatch streams at 95% of --max-sessions on b"
              runbook: "deploy/README.md#alerts: add replicas; new streams get RESOURCE_EXHAUSTED past the limit"
      - eval_time: 25m
        alertname: MixmatchStepSlow
        exp_alerts:
          - exp_labels: {severity: ticket, instance: b}
            exp_annotations:
              summary: "mixmatch p99 model step 49.75ms on b"
              runbook: "deploy/README.md#alerts: CPU starved (requests too low) or too many streams per replica"
      - eval_time: 25m
        alertname: MixmatchJobsFailing
        exp_alerts:
          - exp_labels: {severity: ticket, instance: b}
            exp_annotations:
              summary: "1 augmentation jobs failed in 30 min on b"
              runbook: "deploy/README.md#alerts: GetJob says why (Job.error)"
      - eval_time: 25m
        alertname: MixmatchModelLoadFailed
        exp_alerts:
          - exp_labels: {severity: page, instance: b, model: sbu-online, version: "3"}
            exp_annotations:
              summary: "mixmatch model sbu-online/3 failed to load on b"
              runbook: "deploy/README.md#alerts: ListModels' last_load_error says why"
      - eval_time: 25m
        alertname: MixmatchGenerateRejected
        exp_alerts:
          - exp_labels: {severity: ticket, instance: b}
            exp_annotations:
              summary: "mixmatch refuses Generate calls (queue full) on b"
              runbook: "deploy/README.md#alerts: raise --work-threads or add replicas"
