#!/bin/bash
# A camera whose video source runs out fails cleanly: the vision service exits
# with an error naming the source (exit code 1, not an abort: a video frame is
# taken in the camera's own thread, never in Fast DDS's). The camera is an extra one for
# robot 1 in the paper's run (formation run --vision takes geometric or render
# only), reading the six frames of `formation vision-demo` as a video.
# Usage: video_end_run.sh BIN_DIR SOURCE_DIR DOMAIN OUT_DIR
set -u
bin=$1 src=$2 domain=$3 out=$4
rm -rf "$out" && mkdir -p "$out"
"$bin/formation" vision-demo --out "$out/frames" > "$out/frames.log" 2>&1 || { echo "FAIL: vision-demo"; exit 1; }
video="$out/frames/frame%d.png"
if "$bin/formation" run "$src/deploy/scenarios/paper_simulation.pbtxt" --domain "$domain" --out "$out/run" \
     --extra "formation_vision --robot 1 --source video:$video" > "$out/run.log" 2>&1; then
  echo "FAIL: the run succeeded with a camera on a six-frame video"; exit 1
fi
log="$out/run/logs/extra0-formation_vision.log"
if ! grep -q "extra0-formation_vision failed (exit code 1" "$out/run.log"; then
  echo "FAIL: the video camera did not exit with its error (an abort or a hang?):"; tail -5 "$out/run.log"; exit 1
fi
if ! grep -q "formation_vision: error: video source $video ended" "$log"; then
  echo "FAIL: the camera's log does not name the video source that ended:"; tail -3 "$log"; exit 1
fi
echo "ok: $(grep -h 'extra0-formation_vision failed' "$out/run.log")"
echo "    $(grep -h 'ended' "$log")"
