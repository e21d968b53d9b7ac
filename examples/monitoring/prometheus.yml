# A Prometheus scrape configuration for a lab of rigs: one qbeamd per rig, each on its bench PC.
# qbeamd listens on loopback by default; to be scraped from another host, bind the API to the
# bench PC's address with a token (docs/CONFIG.md) and widen IPAddressAllow= in a drop-in.
# /metrics needs no token.
global:
  scrape_interval: 15s
rule_files:
  - qbeam-alerts.yml
scrape_configs:
  - job_name: qbeam
    static_configs:
      - targets: ["rig1.lab:8080", "rig2.lab:8080"]
