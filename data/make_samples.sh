#!/usr/bin/env bash
# Regenerate the sample logs in data/ from the simulator (deterministic: fixed seeds).
set -euo pipefail
cd "$(dirname "$0")"
sysid simulate --experiment balance --seconds 60 --seed 1 --robot nxtway_gs --faults --out .
sysid simulate --experiment balance --seconds 60 --seed 2 --robot nxtway_gs --faults --out .
sysid simulate --experiment yaw --seconds 30 --seed 3 --robot nxtway_gs --faults --amplitude 20 --band 0 0.1 --out .
