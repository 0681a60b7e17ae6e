#!/usr/bin/env bash
# Run sepassured against ArduPlane SITL built from your own ArduPilot checkout.
#
#   sitl/run-ardupilot.sh [ARDUPILOT_DIR] [--traffic inject|sim|none] [--scenario FILE]
#                         [--seed N] [--inject-delay S] [--param-names auto|4.6|4.7]
#                         [--port-offset N] [--dry-run]
#
# ARDUPILOT_DIR (or the ARDUPILOT_DIR environment variable) is the root of an ArduPilot
# checkout whose SITL is built (Tools/autotest/sim_vehicle.py, build/sitl/bin/arduplane:
# ./waf configure --board sitl && ./waf plane). The script
#   1. writes the boot parameters: sitl/ardupilot.parm (4.5/4.6 names) or, for ArduPilot
#      4.7 and later, sitl/ardupilot-4.7.parm, plus sitl/ardupilot-simadsb.parm with
#      --traffic sim;
#   2. starts ArduPlane SITL through sim_vehicle.py -N (no rebuild, no reconfigure),
#      MAVProxy in daemon mode (no prompt to type at) with its usual output (a ground
#      station on 14550) plus 14593 and 14594 for `sepassured inject`, SERIAL2 -> 14591
#      (daemon telemetry) and SERIAL5 -> 14592 (daemon MAVSDK), and fails loudly when
#      SITL is not up within its wait;
#   3. starts `sepassured run --config sitl/ardupilot.yaml`;
#   4. with --traffic inject (the default) starts `sepassured inject SCENARIO
#      --origin-from-ownship --mission-from ...`, which waits until the plane flies a leg
#      of its mission (--wait-leg: armed in AUTO, past the take-off, level) before it
#      places the encounter there; --inject-delay S starts it after S seconds instead.
# A ground station (UDP 14550) still has to load a mission, arm and switch to AUTO;
# `sepassured sitl-eval` does all of it unattended.
# --port-offset N adds N to 14591-14594, writing a copy of sitl/ardupilot.yaml with those
# ports to the log directory, so that this set-up and sitl/run-px4.sh can run side by
# side (MAVProxy's 14550 does not move).
# Every command is printed before it runs; logs go to $SITL_LOG_DIR (default a new
# directory under /tmp). Ctrl-C (or any exit) stops the injector, then the daemon (which
# restores the operator's mission), then SITL.
#
# Environment: ARDUPILOT_DIR, SEPASSURED (default: sepassured), SITL_LOG_DIR,
# SIM_VEHICLE_ARGS (extra sim_vehicle.py arguments, split on spaces, e.g. "-L KSFO").
set -euo pipefail

# Ports on 127.0.0.1 (before --port-offset); sitl/ardupilot.yaml and sitl/README.md use them.
readonly DAEMON_TELEMETRY_PORT=14591
readonly DAEMON_MAVSDK_PORT=14592
readonly INJECT_PORT=14593
readonly INJECT_MISSION_PORT=14594
# How long SITL gets to come up (seconds; sim_vehicle.py -N starts it in 5-30);
# SITL_BOOT_WAIT_S overrides it.
readonly BOOT_WAIT_S="${SITL_BOOT_WAIT_S:-600}"

SITL_DIR="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
readonly SITL_DIR

usage() {
    sed -n '2,33p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'
}

ap_dir="${ARDUPILOT_DIR:-}"
traffic=inject
scenario="$SITL_DIR/scenarios/sitl_head_on.yaml"
seed=0
inject_delay=""
param_names=auto
port_offset=0
dry_run=0
while (($#)); do
    case "$1" in
        --traffic) traffic="${2:?--traffic needs inject, sim or none}"; shift 2 ;;
        --scenario) scenario="${2:?--scenario needs a file}"; shift 2 ;;
        --seed) seed="${2:?--seed needs a number}"; shift 2 ;;
        --inject-delay) inject_delay="${2:?--inject-delay needs seconds}"; shift 2 ;;
        --param-names) param_names="${2:?--param-names needs auto, 4.6 or 4.7}"; shift 2 ;;
        --port-offset) port_offset="${2:?--port-offset needs a number}"; shift 2 ;;
        --dry-run) dry_run=1; shift ;;
        -h | --help) usage; exit 0 ;;
        -*) echo "run-ardupilot.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
        *) ap_dir="$1"; shift ;;
    esac
done

case "$traffic" in inject | sim | none) ;; *)
    echo "run-ardupilot.sh: --traffic: expected inject, sim or none, got '$traffic'" >&2
    exit 2 ;;
esac
case "$param_names" in auto | 4.6 | 4.7) ;; *)
    echo "run-ardupilot.sh: --param-names: expected auto, 4.6 or 4.7, got '$param_names'" >&2
    exit 2 ;;
esac
if ! [[ "$port_offset" =~ ^[0-9]+$ ]] || ((port_offset > 900)); then
    echo "run-ardupilot.sh: --port-offset: expected 0..900, got '$port_offset'" >&2
    exit 2
fi
if [[ -z "$ap_dir" ]]; then
    echo "run-ardupilot.sh: give the ArduPilot checkout as an argument or in ARDUPILOT_DIR" >&2
    exit 2
fi
sim_vehicle="$ap_dir/Tools/autotest/sim_vehicle.py"
if [[ ! -f "$sim_vehicle" ]]; then
    if ((dry_run)); then
        echo "# (dry run) $sim_vehicle does not exist"
    else
        echo "run-ardupilot.sh: $sim_vehicle not found: is $ap_dir an ArduPilot checkout?" >&2
        exit 2
    fi
fi
sepassured="${SEPASSURED:-sepassured}"

# ArduPilot 4.7 renamed SYSID_THISMAV to MAV_SYSID and the stream rates SRn_* to
# MAV<n+1>_* (the MAVLink parameters moved into the GCS library). A 4.6 checkout still
# declares SYSID_THISMAV in ArduPlane/Parameters.cpp.
if [[ "$param_names" == auto ]]; then
    if [[ -f "$ap_dir/ArduPlane/Parameters.cpp" ]] &&
        ! grep -q '"SYSID_THISMAV"' "$ap_dir/ArduPlane/Parameters.cpp"; then
        param_names=4.7
    else
        param_names=4.6
    fi
fi

log_dir="${SITL_LOG_DIR:-$(mktemp -d /tmp/sepassured-sitl-ardupilot.XXXXXX)}"
mkdir -p "$log_dir"
telemetry_port=$((DAEMON_TELEMETRY_PORT + port_offset))
mavsdk_port=$((DAEMON_MAVSDK_PORT + port_offset))
inject_port=$((INJECT_PORT + port_offset))
inject_mission_port=$((INJECT_MISSION_PORT + port_offset))
base_parm="$SITL_DIR/ardupilot.parm"
if [[ "$param_names" == 4.7 ]]; then base_parm="$SITL_DIR/ardupilot-4.7.parm"; fi
parm="$log_dir/sepassured-boot.parm"
# With --traffic sim, sitl/ardupilot-simadsb.parm's values replace the base file's (its
# names are the same in 4.6 and 4.7).
overlay=/dev/null
if [[ "$traffic" == sim ]]; then overlay="$SITL_DIR/ardupilot-simadsb.parm"; fi
awk 'FNR == NR { if ($1 !~ /^#/ && NF >= 2) { over[$1] = 1 }; lines[++n] = $0; next }
     !(($1 in over) && $1 !~ /^#/) { print }
     END { for (i = 1; i <= n; i++) print lines[i] }' \
    "$overlay" "$base_parm" >"$parm"
config="$SITL_DIR/ardupilot.yaml"
if ((port_offset)); then
    config="$log_dir/ardupilot.yaml"
    sed -e "s/127\.0\.0\.1:$DAEMON_TELEMETRY_PORT/127.0.0.1:$telemetry_port/" \
        -e "s/127\.0\.0\.1:$DAEMON_MAVSDK_PORT/127.0.0.1:$mavsdk_port/" \
        "$SITL_DIR/ardupilot.yaml" >"$config"
fi

me=run-ardupilot.sh
# shellcheck source-path=SCRIPTDIR source=common.sh
source "$(dirname "${BASH_SOURCE[0]}")/common.sh"

echo "run-ardupilot.sh: ArduPilot $ap_dir (parameter names $param_names), traffic: $traffic"
echo "run-ardupilot.sh: boot parameters in $parm (from $base_parm)"
if ((port_offset)); then
    echo "run-ardupilot.sh: daemon config with the ports moved by $port_offset: $config"
fi

sitl_cmd=("$sim_vehicle" -v ArduPlane -N -w
    --add-param-file "$parm"
    -A "--serial2=udpclient:127.0.0.1:$telemetry_port --serial5=udpclient:127.0.0.1:$mavsdk_port"
    --out "127.0.0.1:$inject_port" --out "127.0.0.1:$inject_mission_port"
    --mavproxy-args=--daemon)
if [[ -n "${SIM_VEHICLE_ARGS:-}" ]]; then
    read -r -a extra <<<"$SIM_VEHICLE_ARGS"
    sitl_cmd+=("${extra[@]}")
fi
start "$ap_dir/ArduPlane" sitl "${sitl_cmd[@]}"

if ((!dry_run)); then
    echo "run-ardupilot.sh: waiting up to $BOOT_WAIT_S s for SITL and MAVProxy ..."
    up=0
    for _ in $(seq 1 $((BOOT_WAIT_S * 2))); do
        if grep -qE 'online system|Detected vehicle|Received [0-9]+ parameters' "$log_dir/sitl.log"; then
            up=1
            break
        fi
        if ! kill -0 "${pids[0]}" 2>/dev/null; then
            echo "run-ardupilot.sh: SITL exited; the end of $log_dir/sitl.log:" >&2
            tail -20 "$log_dir/sitl.log" >&2
            exit 1
        fi
        sleep 0.5
    done
    if ((!up)); then
        echo "run-ardupilot.sh: SITL did not come up in $BOOT_WAIT_S s (no vehicle in MAVProxy's log); the end of $log_dir/sitl.log:" >&2
        tail -20 "$log_dir/sitl.log" >&2
        exit 1
    fi
fi

start "$PWD" daemon "$sepassured" run --config "$config"

cat <<MSG
run-ardupilot.sh: SITL and the daemon are up. In your ground station (UDP 14550):
  load sitl/missions/cmac-north.waypoints (takeoff + 8 km legs), arm, switch to AUTO
  (MAVProxy runs as a daemon: it has no prompt); or let sepassured sitl-eval do all of
  it unattended. Watch for STATUSTEXT "DAA: ..." and COLLISION messages; the daemon
  logs to $log_dir/daemon.log.
MSG

if [[ "$traffic" == inject ]]; then
    when=(--wait-leg)
    if [[ -n "$inject_delay" ]]; then
        echo "run-ardupilot.sh: injecting in $inject_delay s"
        ((dry_run)) || sleep "$inject_delay"
        when=()
    else
        echo "run-ardupilot.sh: the injector waits until the plane flies a leg of its mission"
    fi
    start "$PWD" inject "$sepassured" inject "$scenario" --to "udpin:127.0.0.1:$inject_port" \
        --origin-from-ownship --mission-from "udpin://127.0.0.1:$inject_mission_port" \
        "${when[@]}" --seed "$seed" --ownship-timeout 1800
elif [[ "$traffic" == sim ]]; then
    echo "run-ardupilot.sh: SITL's own simulated ADS-B traffic (SIM_ADSB_COUNT) is on"
fi

if ((dry_run)); then
    trap - EXIT
    exit 0
fi
echo "run-ardupilot.sh: running; Ctrl-C stops everything"
while true; do
    for pid in "${pids[@]}"; do
        if ! kill -0 "$pid" 2>/dev/null; then
            echo "run-ardupilot.sh: process group $pid ended; stopping the rest"
            exit 0
        fi
    done
    sleep 1
done
