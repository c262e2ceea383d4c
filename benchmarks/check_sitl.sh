#!/usr/bin/env bash
# emcon-companion check against the real ArduCopter SITL on a socat pty pair, and the failures a
# missing device and an unknown config key give (the exit status after each). Usage, from the
# project root:   bash benchmarks/check_sitl.sh
# SITL binary: $EMCON_SITL_BINARY or ../shared/sitl/arducopter; ports: $BASE (47100) and $ZPORT
# (47447) must be free. Ends what it started by pid.
set -u
cd "$(dirname "$0")/.."
SITL_BIN=${EMCON_SITL_BINARY:-../shared/sitl/arducopter}
BASE=${BASE:-47100}
ZPORT=${ZPORT:-47447}
D=$(mktemp -d /tmp/emcon-check-XXXX)
socat -d -d pty,raw,echo=0,link="$D/fc" pty,raw,echo=0,link="$D/companion" 2>"$D/socat.log" &
SOCAT=$!
sleep 0.5
mkdir -p "$D/sitl"
(cd "$D/sitl" && exec "$OLDPWD/$SITL_BIN" --model + --speedup 3 \
    --defaults "$(dirname "$OLDPWD/$SITL_BIN")/copter.parm" -w --base-port "$BASE" \
    --rc-in-port $((BASE + 90)) -I 0 --sysid 4 --home -35.363261,149.165230,584,0 \
    --serial0 tcp:0 --serial1 "uart:$D/fc:921600" >"$D/sitl/out.log" 2>&1) &
SITL=$!
.venv/bin/emcon-simhost router --listen "tcp/127.0.0.1:$ZPORT" >"$D/router.log" 2>&1 &
ROUTER=$!
trap 'kill $ROUTER $SITL $SOCAT 2>/dev/null; wait 2>/dev/null' EXIT
sleep 20 # the EKF has a position about 14 s after the start at speedup 3
Z="tcp/127.0.0.1:$ZPORT"
run() { echo "\$ $*"; "$@"; echo "exit $?"; }
run .venv/bin/emcon-companion check --uav 3 --run field1 --mavlink "serial:$D/companion:921600" \
    --zenoh-connect "$Z"
run .venv/bin/emcon-companion check --uav 3 --run field1 --mavlink serial:/dev/ttyUSB7:921600 \
    --zenoh-connect "$Z"
run .venv/bin/emcon-companion --uav 3 --run field1 --mavlink serial:/dev/ttyUSB7:921600 \
    --zenoh-connect "$Z"
printf 'uav = 3\nrun = "field1"\nmavlink = "serial:%s/companion:921600"\nzenoh-connect = ["%s"]\nstream-rate = 4\n' \
    "$D" "$Z" >"$D/companion.toml"
echo "\$ cat $D/companion.toml" && cat "$D/companion.toml"
run .venv/bin/emcon-companion --config "$D/companion.toml"
echo "load average: $(cut -d' ' -f1-3 /proc/loadavg)"
