# Recording rules and alerts for mixmatch-server. Every metric named here is exposed by a
# running server (tests/deploy/metrics_used_test.py checks it); `promtool test rules` runs
# tests/mixmatch.rules.test.yml against them (CTest: deploy.rules).
groups:
  - name: mixmatch.recording
    rules:
      # Answers per second, and the share of answers later than the 90 fps frame budget
      # (11.1 ms, a bucket of mixmatch_frame_latency_seconds of its own).
      - record: mixmatch:frames_out:rate5m
        expr: sum by (instance) (rate(mixmatch_frames_out_total[5m]))
      - record: mixmatch:frame_latency_seconds:p99_5m
        expr: histogram_quantile(0.99, sum by (instance, le) (rate(mixmatch_frame_latency_seconds_bucket[5m])))
      - record: mixmatch:frames_over_budget:ratio5m
        expr: |
          1 - sum by (instance) (rate(mixmatch_frame_latency_seconds_bucket{le="0.0111"}[5m]))
            / sum by (instance) (rate(mixmatch_frame_latency_seconds_count[5m]))
      - record: mixmatch:step_duration_seconds:p99_5m
        expr: histogram_quantile(0.99, sum by (instance, le) (rate(mixmatch_step_duration_seconds_bucket[5m])))
      - record: mixmatch:sessions:utilisation
        expr: mixmatch_active_sessions / mixmatch_session_limit

  - name: mixmatch.alerts
    rules:
      - alert: MixmatchFrameLatencyOverBudget
        # p99 of leader frame in to answer out, server side, above the 90 fps budget.
        expr: mixmatch:frame_latency_seconds:p99_5m > 0.0111 and mixmatch:frames_out:rate5m > 1
        for: 10m
        labels: {severity: page}
        annotations:
          summary: "mixmatch p99 answer latency {{ $value | humanizeDuration }} > 11.1 ms on {{ $labels.instance }}"
          runbook: "deploy/README.md#alerts: the step is slow or the host is overloaded; see MixmatchStepSlow and the batch size"
      - alert: MixmatchFramesDropped
        # Answers dropped because a client read too slowly (--stream-queue).
        expr: sum by (instance) (rate(mixmatch_frames_dropped_total[5m])) > 0
        for: 10m
        labels: {severity: ticket}
        annotations:
          summary: "mixmatch drops {{ $value | humanize }} answers/s on {{ $labels.instance }}"
          runbook: "deploy/README.md#alerts: slow clients or a saturated network"
      - alert: MixmatchSessionsNearLimit
        expr: mixmatch:sessions:utilisation > 0.9
        for: 5m
        labels: {severity: page}
        annotations:
          summary: "mixmatch streams at {{ $value | humanizePercentage }} of --max-sessions on {{ $labels.instance }}"
          runbook: "deploy/README.md#alerts: add replicas; new streams get RESOURCE_EXHAUSTED past the limit"
      - alert: MixmatchStepSlow
        # One batched model step takes more than half of the 15 fps model period (66.7 ms).
        expr: mixmatch:step_duration_seconds:p99_5m > 0.0333
        for: 10m
        labels: {severity: ticket}
        annotations:
          summary: "mixmatch p99 model step {{ $value | humanizeDuration }} on {{ $labels.instance }}"
          runbook: "deploy/README.md#alerts: CPU starved (requests too low) or too many streams per replica"
      - alert: MixmatchJobsFailing
        expr: sum by (instance) (increase(mixmatch_jobs_finished_total{state="failed"}[30m])) > 0
        labels: {severity: ticket}
        annotations:
          summary: "{{ $value | humanize }} augmentation jobs failed in 30 min on {{ $labels.instance }}"
          runbook: "deploy/README.md#alerts: GetJob says why (Job.error)"
      - alert: MixmatchModelLoadFailed
        # A version folder that did not load; an older copy may still serve (load_ok false).
        expr: min by (instance, model, version) (mixmatch_model_load_ok) == 0
        for: 5m
        labels: {severity: page}
        annotations:
          summary: "mixmatch model {{ $labels.model }}/{{ $labels.version }} failed to load on {{ $labels.instance }}"
          runbook: "deploy/README.md#alerts: ListModels' last_load_error says why"
      - alert: MixmatchGenerateRejected
        expr: sum by (instance) (rate(mixmatch_generate_rejected_total[5m])) > 0
        for: 10m
        labels: {severity: ticket}
        annotations:
          summary: "mixmatch refuses Generate calls (queue full) on {{ $labels.instance }}"
          runbook: "deploy/README.md#alerts: raise --work-threads or add replicas"
