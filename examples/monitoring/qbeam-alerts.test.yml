# promtool test rules qbeam-alerts.test.yml: each alert fires on the series that should raise it,
# and stays quiet on a healthy rig.
rule_files:
  - qbeam-alerts.yml
evaluation_interval: 15s
tests:
  - name: a healthy rig raises nothing
    interval: 15s
    input_series:
      - series: 'up{job="qbeam", instance="rig1:8080"}'
        values: "1x40"
      - series: 'qbeam_loop_periods_total{job="qbeam", instance="rig1:8080"}'
        values: "0+47x40"
      - series: 'qbeam_loop_overruns_total{job="qbeam", instance="rig1:8080"}'
        values: "0x40"
      - series: 'qbeam_plant_link_up{job="qbeam", instance="rig1:8080"}'
        values: "1x40"
      - series: 'qbeam_fault_latched{job="qbeam", instance="rig1:8080"}'
        values: "0x40"
      - series: 'qbeam_realtime{job="qbeam", instance="rig1:8080"}'
        values: "1x40"
      - series: 'qbeam_memory_locked{job="qbeam", instance="rig1:8080"}'
        values: "1x40"
      - series: 'qbeam_persistence_ok{job="qbeam", instance="rig1:8080"}'
        values: "1x40"
    alert_rule_test:
      - { eval_time: 9m, alertname: QbeamDown, exp_alerts: [] }
      - { eval_time: 9m, alertname: QbeamLoopStalled, exp_alerts: [] }
      - { eval_time: 9m, alertname: QbeamLoopOverruns, exp_alerts: [] }
      - { eval_time: 9m, alertname: QbeamRigLinkDown, exp_alerts: [] }
      - { eval_time: 9m, alertname: QbeamFaultLatched, exp_alerts: [] }
      - { eval_time: 9m, alertname: QbeamNotRealtime, exp_alerts: [] }
      - { eval_time: 9m, alertname: QbeamNotSaving, exp_alerts: [] }
  - name: a rig in trouble raises each alert
    interval: 15s
    input_series:
      - series: 'up{job="qbeam", instance="rig2:8080"}'
        values: "1x20 0x20"
      - series: 'qbeam_loop_periods_total{job="qbeam", instance="rig2:8080"}'
        values: "0+47x8 376x12"
      - series: 'qbeam_loop_overruns_total{job="qbeam", instance="rig2:8080"}'
        values: "0x4 3x36"
      - series: 'qbeam_plant_link_up{job="qbeam", instance="rig2:8080"}'
        values: "1x4 0x36"
      - series: 'qbeam_fault_latched{job="qbeam", instance="rig2:8080"}'
        values: "0x4 1x36"
      - series: 'qbeam_realtime{job="qbeam", instance="rig2:8080"}'
        values: "0x40"
      - series: 'qbeam_memory_locked{job="qbeam", instance="rig2:8080"}'
        values: "1x40"
      - series: 'qbeam_persistence_ok{job="qbeam", instance="rig2:8080"}'
        values: "1x4 0x36"
    alert_rule_test:
      - eval_time: 2m
        alertname: QbeamLoopOverruns
        exp_alerts:
          - exp_labels: { severity: warning, job: qbeam, instance: "rig2:8080" }
            exp_annotations:
              summary: "qbeamd on rig2:8080 overran control periods in the last 5 min"
              description: "A period's work or wake-up took longer than the period (docs/REALTIME.md: PM QoS, isolcpus, other load)."
      - eval_time: 2m
        alertname: QbeamRigLinkDown
        exp_alerts:
          - exp_labels: { severity: critical, job: qbeam, instance: "rig2:8080" }
            exp_annotations:
              summary: "the rig's serial link on rig2:8080 is down"
              description: "The board is unplugged, reset or silent; the loop holds safe until it is back and the fault is reset."
      - eval_time: 2m
        alertname: QbeamFaultLatched
        exp_alerts:
          - exp_labels: { severity: critical, job: qbeam, instance: "rig2:8080" }
            exp_annotations:
              summary: "qbeamd on rig2:8080 latched safe mode"
              description: "An e-stop, a fault of the rig or a watchdog trip levelled the beam; POST /api/v1/fault/reset once its cause is gone."
      - eval_time: 4m
        alertname: QbeamLoopStalled
        exp_alerts:
          - exp_labels: { severity: critical, job: qbeam, instance: "rig2:8080" }
            exp_annotations:
              summary: "qbeamd's control loop on rig2:8080 has stopped running periods"
              description: "The API answers but no control period ran for a minute; systemd's watchdog (WatchdogSec=10s) should have restarted it."
      - eval_time: 6m
        alertname: QbeamNotRealtime
        exp_alerts:
          - exp_labels: { severity: warning, job: qbeam, instance: "rig2:8080" }
            exp_annotations:
              summary: "qbeamd on rig2:8080 runs without SCHED_FIFO or locked memory"
              description: "See GET /api/v1/status loop.realtime and loop.memory_lock_error; the unit's LimitRTPRIO and LimitMEMLOCK allow both."
      - eval_time: 3m
        alertname: QbeamNotSaving
        exp_alerts:
          - exp_labels: { severity: warning, job: qbeam, instance: "rig2:8080" }
            exp_annotations:
              summary: "qbeamd on rig2:8080 cannot save what it learns"
              description: "The state directory is full or read-only; GET /api/v1/status persistence names the file."
      - eval_time: 7m
        alertname: QbeamDown
        exp_alerts:
          - exp_labels: { severity: critical, job: qbeam, instance: "rig2:8080" }
            exp_annotations:
              summary: "qbeamd on rig2:8080 does not answer /metrics"
              description: "The daemon is stopped, crashed or unreachable; systemd's watchdog restarts a hung one."
