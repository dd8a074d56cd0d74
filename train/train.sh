#!/usr/bin/env bash
# One command to (re)train fovea's models. It makes its own venv (train/.venv), renders the
# data set with the project's scene, trains, validates, exports ONNX into models/ and writes
# the model card. CPU is fine (a few hours on 2 cores); a CUDA GPU is used when torch sees one.
#
#   train/train.sh detector        # YOLO-11n detect (ball, player, referee, text)
#   EPOCHS=5 TRAIN_IMAGES=100 train/train.sh detector    # a quick smoke run
#   RESUME=1 EPOCHS=22 train/train.sh detector   # continue an interrupted run (new length 22)
#     (the detector trains in two stages: EPOCHS for stage 1, EPOCHS2 for the fine-tune)
#   train/train.sh detector-p2     # a stride-4 level for the ball: fovea-yolo11n-det-p2 (configs/small-objects.toml)
#   train/train.sh detector-256    # fine-tune the trained detector at 256 for configs/low-latency.toml
#   train/train.sh detector-pets09 # fine-tune it on PETS09-S2L1 frames 1-400 for the footage evaluation
#   train/train.sh policy          # ROI encoder + the two learned policies (tracking, text)
#   train/train.sh policy-p2       # the tracking policy on the stride-4 detector's features, with the
#                                  # committed encoder: fovea-policy-tracking-p2 (configs/small-objects.toml)
#   SCENES=8 TRACKING_ITERS=300 TEXT_ITERS=300 train/train.sh policy   # a quick smoke run
#   DETECTOR=models/detector/fovea-yolo11n-det-p2-480x288.onnx MODELS_OUT=/tmp/p2 train/train.sh policy
#                                  # the policies on another detector's features (default: the committed one)
#
# MODELS_OUT=DIR writes the models and cards there instead of models/ (models/detector,
# models/policy); DATA_DIR=DIR renders the data sets there instead of train/data. A smoke run
# with both set leaves the committed models untouched.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/.." && pwd)"
what="${1:-detector}"

# The venv with this pipeline's pinned requirements and the project itself (editable).
case "$what" in policy | policy-p2) pipeline=policy ;; *) pipeline=detector ;; esac
"$here/setup-venv.sh" "$pipeline"
py="$here/.venv/bin/python"

# The whole workspace, as every other release build here: building one package alone unifies
# features differently and recompiles tract.
(cd "$root" && cargo build --release --locked --workspace --bins)
export YOLO_CONFIG_DIR="$here/runs/.ultralytics" YOLO_OFFLINE=1
models="${MODELS_OUT:-$root/models}"
datadir="${DATA_DIR:-$here/data}"
mkdir -p "$models" "$datadir"
models="$(cd "$models" && pwd)" datadir="$(cd "$datadir" && pwd)"

# Renders a detector data set: OUT TRAIN VAL SEED LABELS [extra `fovea dataset detector` flags].
render_detector_data() {
  "$root/target/release/fovea" dataset detector --out "$1" \
    --train "$2" --val "$3" --seed "$4" --labels "$5" "${@:6}"
}
# The committed saliency detector's weights, in $init: what detector-256, detector-obb,
# detector-pets09 and detector-p2 start from. `detector` writes them, and they are committed
# (models/detector/fovea-yolo11n-det.pt), so a fine-tune needs no retraining first.
need_detect_model() {
  init="$root/models/detector/fovea-yolo11n-det.pt"
  [[ -f "$init" ]] || { echo "train.sh $what: $init missing; run train/train.sh detector first" >&2; exit 2; }
}

case "$what" in
  detector)
    # Stage 1: from random weights, boxes grown to 8 px (its ONNX files stay in runs/).
    data="$datadir/detect"
    render_detector_data "$data" "${TRAIN_IMAGES:-1600}" "${VAL_IMAGES:-400}" 2026 detect
    cd "$here"
    "$py" -m detector.train --task detect --data "$data/data.yaml" \
      --epochs "${EPOCHS:-10}" --imgsz 480 --export-hw "288,480" --batch 16 \
      --runs "$here/runs" --name fovea-yolo11n-det --out "$here/runs/stage1-onnx" ${RESUME:+--resume}
    # Stage 2: the whole model fine-tuned on a fresh render with boxes grown to 12 px, which
    # gives the ball (3-6 px at the FFoV) an anchor of its own; this is the committed model.
    data2="$datadir/detect2"
    render_detector_data "$data2" "${TRAIN_IMAGES:-1600}" "${VAL_IMAGES:-400}" 2026 detect --min-box 12
    "$py" -m detector.train --task detect --data "$data2/data.yaml" \
      --finetune "$here/runs/fovea-yolo11n-det-best.pt" --epochs "${EPOCHS2:-6}" --imgsz 480 \
      --export-hw "288,480;160,256" --batch 16 --runs "$here/runs" --name fovea-yolo11n-det-stage2 \
      --stem fovea-yolo11n-det --out "$models/detector" ${RESUME:+--resume}
    cp "$here/runs/fovea-yolo11n-det-stage2-best.pt" "$models/detector/fovea-yolo11n-det.pt"
    # The model card's held-out numbers: other scenes (seed 2031), every frame at the default
    # FFoV (0.25 of the sensor's side, budget 1/8), per class.
    heldout="$datadir/detect-heldout-ffov"
    render_detector_data "$heldout" 1 400 2031 detect --min-box 12 --extra-scales 0.25
    "$py" -m detector.val --weights "$here/runs/fovea-yolo11n-det-stage2-best.pt" \
      --data "$heldout/data.yaml" --imgsz 480
    ;;
  detector-p2)
    # The detector that finds the ball (models/detector/README.md, "A stride-4 level for the
    # ball"; the detector of configs/small-objects.toml): the committed
    # model with a fourth detection level at stride 4 (detector/yolo11n-p2.yaml; every committed
    # tensor transferred, the new level random), trained on 256x256 crops of the stage-2 data at
    # the same pixel scale. (a) One epoch of all layers on all crops; (b) layers 0-22 frozen,
    # AdamW lr 0.003, on the crops that hold the ball and a quarter of the others; (c) (b) once
    # more from its best, (d) once more from (c)'s last.
    need_detect_model
    render_detector_data "$datadir/detect2" "${TRAIN_IMAGES:-1600}" "${VAL_IMAGES:-400}" 2026 detect --min-box 12
    render_detector_data "$datadir/detect-heldout-ffov" 1 400 2031 detect --min-box 12 --extra-scales 0.25
    crops="$datadir/detect2-crops"
    cd "$here"
    "$py" -m detector.crops --data "$datadir/detect2" --out "$crops"
    "$py" -m detector.train --task detect --arch detector/yolo11n-p2.yaml --init "$init" \
      --no-warmup --data "$crops/data.yaml" --epochs 1 --imgsz 256 --export-hw "288,480" --batch 16 --nbs 16 \
      --cls-pw 0.5 --runs "$here/runs" --name fovea-yolo11n-det-p2a --out "$here/runs/p2-onnx"
    "$py" -m detector.train --task detect --arch detector/yolo11n-p2.yaml \
      --init "$here/runs/fovea-yolo11n-det-p2a-best.pt" --no-warmup --data "$crops/data-ball.yaml" \
      --epochs "${EPOCHS:-6}" --imgsz 256 --export-hw "288,480" --batch 16 --nbs 16 --cls-pw 0.5 \
      --freeze 23 --lr0 0.003 --runs "$here/runs" --name fovea-yolo11n-det-p2b --out "$here/runs/p2-onnx"
    # (c) (b) again from its best.pt (fovea-yolo11n-det-p2-wip.pt of 68d456a), and (d) once more
    # from (c)'s last.pt, each with a fresh learning-rate schedule. (d)'s last epoch is the
    # model (the crops' fitness picks earlier best.pt files, which find less of the ball on the
    # whole held-out frames); it is validated there, exported, and copied into models/. The
    # held-out table goes into its card (fovea-yolo11n-det-p2.json) by hand.
    "$py" -m detector.train --task detect --arch detector/yolo11n-p2.yaml \
      --init "$here/runs/fovea-yolo11n-det-p2b-best.pt" --no-warmup --data "$crops/data-ball.yaml" \
      --epochs "${EPOCHS_C:-4}" --imgsz 256 --export-hw "288,480" --batch 16 --nbs 16 --cls-pw 0.5 \
      --freeze 23 --lr0 0.003 --runs "$here/runs" --name fovea-yolo11n-det-p2d --out "$here/runs/p2-onnx"
    "$py" -m detector.train --task detect --arch detector/yolo11n-p2.yaml \
      --init "$here/runs/fovea-yolo11n-det-p2d/weights/last.pt" --no-warmup --data "$crops/data-ball.yaml" \
      --epochs "${EPOCHS_D:-4}" --imgsz 256 --export-hw "288,480" --batch 16 --nbs 16 --cls-pw 0.5 \
      --freeze 23 --lr0 0.003 --runs "$here/runs" --name fovea-yolo11n-det-p2e --out "$here/runs/p2-onnx"
    final="$here/runs/fovea-yolo11n-det-p2e/weights/last.pt"
    "$py" -m detector.val --weights "$final" \
      --data "$datadir/detect-heldout-ffov/data.yaml" --imgsz 480
    cp "$final" "$models/detector/fovea-yolo11n-det-p2.pt"
    "$py" -m detector.export --weights "$models/detector/fovea-yolo11n-det-p2.pt" \
      --hw 288,480 --out "$models/detector/fovea-yolo11n-det-p2-480x288.onnx"
    ;;
  detector-pets09)
    # The committed detect model fine-tuned on frames 1-400 of the
    # PETS09-S2L1 footage, its Faster R-CNN detections (tests/data/mot) as people labels, for
    # the evaluation on frames 401-795 (eval/scenes/pets09.toml, scripts/eval-pets09.sh).
    need_detect_model
    footage="$root/target/footage/pets09-all"
    "$root/tests/tools/pets09.sh" "$footage" 795
    data="$datadir/pets09"
    "$root/target/release/fovea" dataset footage --out "$data" --frames "$footage/png" \
      --det "$root/tests/data/mot/PETS09-S2L1/det.txt" --first 1 --last 400
    cd "$here"
    "$py" -m detector.train --task detect --data "$data/data.yaml" --finetune "$init" \
      --epochs "${EPOCHS:-12}" --imgsz 256 --export-hw "192,256" --batch 16 \
      --runs "$here/runs" --name fovea-yolo11n-det-pets09 --out "$models/detector" ${RESUME:+--resume}
    ;;
  detector-256)
    # The committed detect model fine-tuned whole at a 256 input for the
    # low-latency configuration (its 256x160 export runs in about a third of the time).
    need_detect_model
    data="$datadir/detect256"
    render_detector_data "$data" "${TRAIN_IMAGES:-400}" "${VAL_IMAGES:-100}" 2026 detect --min-box 12
    cd "$here"
    "$py" -m detector.train --task detect --data "$data/data.yaml" --finetune "$init" \
      --epochs "${EPOCHS:-12}" --imgsz 256 --export-hw "160,256" --batch 16 \
      --runs "$here/runs" --name fovea-yolo11n-det-ft256 --out "$models/detector" ${RESUME:+--resume}
    ;;
  detector-obb)
    # Text as oriented boxes; initialised from the committed detect model.
    need_detect_model
    data="$datadir/obb"
    render_detector_data "$data" "${TRAIN_IMAGES:-200}" "${VAL_IMAGES:-50}" 2027 obb
    cd "$here"
    "$py" -m detector.train --task obb --data "$data/data.yaml" --init "$init" \
      --epochs "${EPOCHS:-8}" --imgsz 480 --export-hw "288,480" --batch 16 --nbs 16 \
      --runs "$here/runs" --name fovea-yolo11n-obb-text --out "$models/detector" ${RESUME:+--resume}
    ;;
  policy)
    # 1. The ROI encoder (MobileNetV3-Small) on object crops; 2. the policies' data sets,
    # made with that encoder through tract; 3. the two Set Transformers (paper A.4 settings).
    out="$models/policy"
    "$root/target/release/fovea" dataset crops --out "$datadir/crops" --count "${CROPS:-6000}"
    cd "$here"
    "$py" -m policy.encoder --data "$datadir/crops" --epochs "${ENCODER_EPOCHS:-6}" --out "$out"
    cd "$root"
    for task in tracking text; do
      "$root/target/release/fovea" dataset policy --task "$task" --out "$datadir/policy-$task" \
        --scenes "${SCENES:-48}" --frames "${FRAMES:-240}" --sample-every 2 --roi-encoder "$out/fovea-mobilenetv3-small-roi96.onnx" \
        ${DETECTOR:+--detector "$DETECTOR"}
    done
    cd "$here"
    "$py" -m policy.train_policy --task tracking --data "$datadir/policy-tracking" \
      --iters "${TRACKING_ITERS:-3000}" --out "$out"
    "$py" -m policy.train_policy --task text --data "$datadir/policy-text" \
      --iters "${TEXT_ITERS:-5000}" --out "$out"
    # What the tracking model relies on (held-out top-1 with inputs blanked).
    "$py" -m policy.probe --data "$datadir/policy-tracking" --model "$out/fovea-policy-tracking.onnx"
    ;;
  policy-p2)
    # The tracking policy of configs/small-objects.toml: the default tracking model's scenes,
    # seed and committed ROI encoder, the stride-4 detector's features (data 519 s, training
    # 424 s here; models/policy/README.md).
    out="$models/policy"
    p2="$datadir/policy-tracking-p2"
    "$root/target/release/fovea" dataset policy --task tracking --out "$p2" \
      --scenes "${SCENES:-48}" --frames "${FRAMES:-240}" --sample-every 2 \
      --roi-encoder "$root/models/policy/fovea-mobilenetv3-small-roi96.onnx" \
      --detector "$root/models/detector/fovea-yolo11n-det-p2-480x288.onnx"
    tmp="$(mktemp -d)"
    cd "$here"
    "$py" -m policy.train_policy --task tracking --data "$p2" \
      --iters "${TRACKING_ITERS:-3000}" --out "$tmp"
    mkdir -p "$out/parity"
    cp "$tmp/fovea-policy-tracking.onnx" "$out/fovea-policy-tracking-p2.onnx"
    cp "$tmp/fovea-policy-tracking.json" "$out/fovea-policy-tracking-p2.json"
    rm -rf "$out/parity/tracking-p2"
    cp -r "$tmp/parity/tracking" "$out/parity/tracking-p2"
    rm -rf "$tmp"
    ;;
  *)
    echo "usage: train/train.sh detector|detector-p2|detector-256|detector-obb|detector-pets09|policy|policy-p2" >&2
    exit 2
    ;;
esac
