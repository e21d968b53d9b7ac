# Prometheus alerting rules for qbeamd (one daemon per rig; `instance` names the rig).
# Load with `rule_files: [qbeam-alerts.yml]` in prometheus.yml; checked by `promtool check rules`
# and `promtool test rules qbeam-alerts.test.yml` in the test suite.
groups:
  - name: qbeam
    rules:
      - alert: QbeamDown
        expr: up{job="qbeam"} == 0
        for: 1m
        labels:
          severity: critical
        annotations:
          summary: "qbeamd on {{ $labels.instance }} does not answer /metrics"
          description: "The daemon is stopped, crashed or unreachable; systemd's watchdog restarts a hung one."
      - alert: QbeamLoopStalled
        # The control loop's period counter stops while the daemon still answers: the watchdog's
        # condition, seen from outside.
        expr: rate(qbeam_loop_periods_total[1m]) == 0 and up{job="qbeam"} == 1
        for: 1m
        labels:
          severity: critical
        annotations:
          summary: "qbeamd's control loop on {{ $labels.instance }} has stopped running periods"
          description: "The API answers but no control period ran for a minute; systemd's watchdog (WatchdogSec=10s) should have restarted it."
      - alert: QbeamLoopOverruns
        expr: increase(qbeam_loop_overruns_total[5m]) > 0
        labels:
          severity: warning
        annotations:
          summary: "qbeamd on {{ $labels.instance }} overran control periods in the last 5 min"
          description: "A period's work or wake-up took longer than the period (docs/REALTIME.md: PM QoS, isolcpus, other load)."
      - alert: QbeamRigLinkDown
        expr: qbeam_plant_link_up == 0
        for: 30s
        labels:
          severity: critical
        annotations:
          summary: "the rig's serial link on {{ $labels.instance }} is down"
          description: "The board is unplugged, reset or silent; the loop holds safe until it is back and the fault is reset."
      - alert: QbeamFaultLatched
        expr: qbeam_fault_latched == 1
        for: 10s
        labels:
          severity: critical
        annotations:
          summary: "qbeamd on {{ $labels.instance }} latched safe mode"
          description: "An e-stop, a fault of the rig or a watchdog trip levelled the beam; POST /api/v1/fault/reset once its cause is gone."
      - alert: QbeamNotRealtime
        expr: qbeam_realtime == 0 or qbeam_memory_locked == 0
        for: 5m
        labels:
          severity: warning
        annotations:
          summary: "qbeamd on {{ $labels.instance }} runs without SCHED_FIFO or locked memory"
          description: "See GET /api/v1/status loop.realtime and loop.memory_lock_error; the unit's LimitRTPRIO and LimitMEMLOCK allow both."
      - alert: QbeamNotSaving
        expr: qbeam_persistence_ok == 0
        for: 1m
        labels:
          severity: warning
        annotations:
          summary: "qbeamd on {{ $labels.instance }} cannot save what it learns"
          description: "The state directory is full or read-only; GET /api/v1/status persistence names the file."
