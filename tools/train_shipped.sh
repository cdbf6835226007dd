#!/bin/sh
# Train (or resume) one run of the merged paper model for weights/:
#   tools/train_shipped.sh RUN INPUT DATA EPOCHS [more spdnnc train options]
#   tools/train_shipped.sh paper-gray gray build/wdata2 16
# The run folder is build/weights/RUN; re-running continues an interrupted run. Ship it with
#   python tools/ship.py NAME --run build/weights/RUN --data DATA
set -e
RUN=$1; INPUT=$2; DATA=$3; EPOCHS=${4:-16}
shift 4
OUT=build/weights/$RUN
BIN=${BIN:-.venv/bin}
RESUME=""; [ -f "$OUT/last.pt" ] && RESUME=--resume
$BIN/spdnnc train specs/paper/net1.yaml specs/paper/net2.yaml specs/paper/net3.yaml \
  specs/paper/net4.yaml specs/paper/net5.yaml specs/paper/net6.yaml specs/paper/net7.yaml \
  specs/paper/net8.yaml --data "$DATA" --out "$OUT" --input "$INPUT" --target post \
  --recipe default --epochs "$EPOCHS" --patience 4 --batch-size 8 --seed 0 $RESUME "$@"
