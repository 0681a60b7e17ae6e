#!/usr/bin/env bash
# Run sepassured against PX4 SITL (the SIH fixed-wing, headless) from your own PX4 checkout.
#
#   sitl/run-px4.sh [PX4_DIR] [--traffic inject|none] [--scenario FILE] [--seed N]
#                   [--inject-delay S] [--model sihsim_airplane] [--build-dir DIR]
#                   [--port-offset N] [--dry-run]
#
# PX4_DIR (or the PX4_DIR environment variable) is the root of a PX4-Autopilot checkout.
# The script
#   1. builds it when BUILD_DIR/bin/px4 does not exist yet (make px4_sitl_default);
#   2. starts BUILD_DIR/bin/px4 -d (no pxh> shell, which spins at 100 % CPU without a
#      terminal) with PX4_SIM_MODEL=sihsim_airplane PX4_SIMULATOR=sihsim and the home
#      altitude at 0 m (at PX4's default 489 m the SIH plane stalls after its take-off),
#      working in a fresh directory under the log directory, so that no parameters.bson
#      or dataman of an earlier run is loaded and the build's rootfs/ is left alone;
#      PX4's own links stay as they are (ground station 14550, API 14540);
#   3. once PX4 has run its startup script, sets the parameters of sitl/px4-params.txt,
#      stops SITL's camera, gimbal and SIH-display MAVLink links (PX4 runs at most 6) and
#      starts three more with BUILD_DIR/bin/px4-mavlink: to 14591 (daemon telemetry),
#      14592 (daemon MAVSDK) and 14593 (sepassured inject);
#   4. starts `sepassured run --config sitl/px4.yaml`;
#   5. with --traffic inject (the default) starts `sepassured inject SCENARIO
#      --origin-from-ownship --mission-from udpin://127.0.0.1:14540`, which waits until the
#      plane flies a leg of its mission (--wait-leg: armed in AUTO.MISSION, past the
#      take-off, level) before it places the encounter there; --inject-delay S starts it
#      after S seconds instead, without waiting for the leg.
# --port-offset N adds N to 14591-14593 (and PX4's local ends 14691-14693), writing a copy
# of sitl/px4.yaml with those ports to the log directory, so that this set-up and
# sitl/run-ardupilot.sh can run side by side; PX4's own 14550 and 14540 do not move (run
# two SITLs in network namespaces of their own for that: sepassured sitl-eval does).
# PX4's `navigator fake_traffic` cannot stand in for the injector: its reports stay on
# uORB (they lack the flag that makes the ADSB_VEHICLE stream send them).
# Every command is printed before it runs; logs go to $SITL_LOG_DIR (default a new
# directory under /tmp). Ctrl-C (or any exit) stops the injector, then the daemon (which
# restores the operator's mission), then PX4.
#
# Environment: PX4_DIR, SEPASSURED (default: sepassured), SITL_LOG_DIR, PX4_HOME_LAT,
# PX4_HOME_LON, PX4_HOME_ALT (default 0), passed on to PX4. Keep PX4_SIM_SPEED_FACTOR
# unset (1): the daemon runs on the wall clock.
set -euo pipefail

# Ports on 127.0.0.1 (before --port-offset); sitl/px4.yaml and sitl/README.md use them.
readonly DAEMON_TELEMETRY_PORT=14591
readonly DAEMON_MAVSDK_PORT=14592
readonly INJECT_PORT=14593
readonly PX4_API_PORT=14540
# PX4's local ends of the three extra links (PX4 binds these).
readonly PX4_TELEMETRY_LOCAL_PORT=14691
readonly PX4_MAVSDK_LOCAL_PORT=14692
readonly PX4_INJECT_LOCAL_PORT=14693
# Local ports of SITL's own camera, gimbal and SIH display links (px4-rc.mavlink).
readonly PX4_CAMERA_LOCAL_PORT=14280
readonly PX4_GIMBAL_LOCAL_PORT=13030
readonly PX4_SIH_DISPLAY_LOCAL_PORT=19450
# Bytes/s each extra link may use (loopback; PX4's own SITL links use 4000000).
readonly LINK_RATE=2000000
# How long PX4 gets to run its startup script (seconds; it takes 2-10); SITL_BOOT_WAIT_S
# overrides it.
readonly BOOT_WAIT_S="${SITL_BOOT_WAIT_S:-120}"

SITL_DIR="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
readonly SITL_DIR

usage() {
    sed -n '2,42p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'
}

px4_dir="${PX4_DIR:-}"
traffic=inject
scenario="$SITL_DIR/scenarios/sitl_head_on.yaml"
seed=0
inject_delay=""
model=sihsim_airplane
build_dir=""
port_offset=0
dry_run=0
while (($#)); do
    case "$1" in
        --traffic) traffic="${2:?--traffic needs inject or none}"; shift 2 ;;
        --scenario) scenario="${2:?--scenario needs a file}"; shift 2 ;;
        --seed) seed="${2:?--seed needs a number}"; shift 2 ;;
        --inject-delay) inject_delay="${2:?--inject-delay needs seconds}"; shift 2 ;;
        --model) model="${2:?--model needs an SIH model (sihsim_airplane)}"; shift 2 ;;
        --build-dir) build_dir="${2:?--build-dir needs a directory}"; shift 2 ;;
        --port-offset) port_offset="${2:?--port-offset needs a number}"; shift 2 ;;
        --dry-run) dry_run=1; shift ;;
        -h | --help) usage; exit 0 ;;
        -*) echo "run-px4.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
        *) px4_dir="$1"; shift ;;
    esac
done

case "$traffic" in inject | none) ;; *)
    echo "run-px4.sh: --traffic: expected inject or none, got '$traffic'" >&2
    exit 2 ;;
esac
if ! [[ "$port_offset" =~ ^[0-9]+$ ]] || ((port_offset > 900)); then
    echo "run-px4.sh: --port-offset: expected 0..900, got '$port_offset'" >&2
    exit 2
fi
if [[ -z "$px4_dir" ]]; then
    echo "run-px4.sh: give the PX4-Autopilot checkout as an argument or in PX4_DIR" >&2
    exit 2
fi
if [[ ! -f "$px4_dir/Makefile" ]]; then
    if ((dry_run)); then
        echo "# (dry run) $px4_dir/Makefile does not exist"
    else
        echo "run-px4.sh: $px4_dir/Makefile not found: is $px4_dir a PX4-Autopilot checkout?" >&2
        exit 2
    fi
fi
build_dir="${build_dir:-$px4_dir/build/px4_sitl_default}"
sepassured="${SEPASSURED:-sepassured}"
log_dir="${SITL_LOG_DIR:-$(mktemp -d /tmp/sepassured-sitl-px4.XXXXXX)}"
mkdir -p "$log_dir"
telemetry_port=$((DAEMON_TELEMETRY_PORT + port_offset))
mavsdk_port=$((DAEMON_MAVSDK_PORT + port_offset))
inject_port=$((INJECT_PORT + port_offset))

me=run-px4.sh
# shellcheck source-path=SCRIPTDIR source=common.sh
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"

# px4 MODULE ARGS...: a command for the running PX4 (instance 0), through the client
# binaries the SITL build puts next to px4 (what you would type at the pxh> shell).
px4() {
    local module="$1"
    shift
    show "$build_dir/bin/px4-$module" --instance 0 "$@"
    if ((dry_run)); then return 0; fi
    (cd "$work_dir" && "$build_dir/bin/px4-$module" --instance 0 "$@" </dev/null)
}

echo "run-px4.sh: PX4 $px4_dir (build $build_dir), model $model, traffic: $traffic"
if [[ ! -x "$build_dir/bin/px4" ]]; then
    echo "run-px4.sh: $build_dir/bin/px4 not built yet: building it (minutes)"
    show make -C "$px4_dir" px4_sitl_default
    if ((!dry_run)); then make -C "$px4_dir" px4_sitl_default; fi
fi

work_dir="$log_dir/px4"
((dry_run)) || mkdir -p "$work_dir"
config="$SITL_DIR/px4.yaml"
if ((port_offset)); then
    config="$log_dir/px4.yaml"
    echo "run-px4.sh: daemon config with the ports moved by $port_offset: $config"
    sed -e "s/127\.0\.0\.1:$DAEMON_TELEMETRY_PORT/127.0.0.1:$telemetry_port/" \
        -e "s/127\.0\.0\.1:$DAEMON_MAVSDK_PORT/127.0.0.1:$mavsdk_port/" \
        "$SITL_DIR/px4.yaml" >"$config"
fi

start "$work_dir" px4 env PX4_SIM_MODEL="$model" PX4_SIMULATOR=sihsim \
    PX4_HOME_ALT="${PX4_HOME_ALT:-0}" "$build_dir/bin/px4" -d "$build_dir/etc" -w "$work_dir"

if ((!dry_run)); then
    echo "run-px4.sh: waiting for PX4's startup script ..."
    booted=0
    for _ in $(seq 1 $((BOOT_WAIT_S * 2))); do
        if grep -q 'Startup script returned successfully' "$log_dir/px4.log"; then
            booted=1
            break
        fi
        if ! kill -0 "${pids[0]}" 2>/dev/null; then
            echo "run-px4.sh: PX4 exited; the end of $log_dir/px4.log:" >&2
            tail -20 "$log_dir/px4.log" >&2
            exit 1
        fi
        sleep 0.5
    done
    if ((!booted)); then
        echo "run-px4.sh: PX4 did not finish its startup script in $BOOT_WAIT_S s; the end of $log_dir/px4.log:" >&2
        tail -20 "$log_dir/px4.log" >&2
        exit 1
    fi
fi

# Parameters: NAME VALUE lines of sitl/px4-params.txt.
while read -r name value _; do
    [[ -z "$name" || "$name" == \#* ]] && continue
    px4 param set "$name" "$value" || echo "run-px4.sh: warning: could not set $name (see above)" >&2
done <"$SITL_DIR/px4-params.txt"

# PX4 runs at most 6 MAVLink instances (MAVLINK_COMM_NUM_BUFFERS); SITL starts 4 or 5 (ground
# station, API, camera 14280, gimbal 13030, SIH display 19450). Free the last three, which
# this set-up does not use, before adding ours.
for port in "$PX4_CAMERA_LOCAL_PORT" "$PX4_GIMBAL_LOCAL_PORT" "$PX4_SIH_DISPLAY_LOCAL_PORT"; do
    px4 mavlink stop -u "$port" || true
done

# The extra MAVLink links: onboard mode streams GLOBAL_POSITION_INT (50 Hz), HEARTBEAT,
# HOME_POSITION and ADSB_VEHICLE; -x answers FTP, -f forwards messages between links
# started with -f; -o sends to 127.0.0.1:REMOTE from the start.
px4 mavlink start -x -u $((PX4_TELEMETRY_LOCAL_PORT + port_offset)) -o "$telemetry_port" -t 127.0.0.1 -m onboard -r "$LINK_RATE" -f
px4 mavlink start -x -u $((PX4_MAVSDK_LOCAL_PORT + port_offset)) -o "$mavsdk_port" -t 127.0.0.1 -m onboard -r "$LINK_RATE"
px4 mavlink start -x -u $((PX4_INJECT_LOCAL_PORT + port_offset)) -o "$inject_port" -t 127.0.0.1 -m onboard -r "$LINK_RATE" -f

start "$PWD" daemon "$sepassured" run --config "$config"

cat <<EOF
run-px4.sh: PX4 and the daemon are up. In your ground station (UDP 14550): plan a mission
  with a takeoff item and legs of 5 km or more, arm, start it (AUTO.MISSION); or let
  sepassured sitl-eval do all of it unattended.
  Watch for STATUSTEXT "DAA: ..." and COLLISION messages; the daemon logs to
  $log_dir/daemon.log.
EOF

if [[ "$traffic" == inject ]]; then
    when=(--wait-leg)
    if [[ -n "$inject_delay" ]]; then
        echo "run-px4.sh: injecting in $inject_delay s"
        ((dry_run)) || sleep "$inject_delay"
        when=()
    else
        echo "run-px4.sh: the injector waits until the plane flies a leg of its mission"
    fi
    start "$PWD" inject "$sepassured" inject "$scenario" --to "udpin:127.0.0.1:$inject_port" \
        --origin-from-ownship --mission-from "udpin://127.0.0.1:$PX4_API_PORT" \
        "${when[@]}" --seed "$seed" --ownship-timeout 1800
fi

if ((dry_run)); then
    trap - EXIT
    exit 0
fi
echo "run-px4.sh: running; Ctrl-C stops everything"
while true; do
    for pid in "${pids[@]}"; do
        if ! kill -0 "$pid" 2>/dev/null; then
            echo "run-px4.sh: process group $pid ended; stopping the rest"
            exit 0
        fi
    done
    sleep 1
done
