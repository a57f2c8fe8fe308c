# Sourced (never run) to enter the built workspace: the venv, the colcon
# install, the loopback-only DDS profile and a ROS_DOMAIN_ID of this run's own.
_autocal_root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
export VIRTUAL_ENV="$_autocal_root/.venv"
export PATH="$VIRTUAL_ENV/bin:$PATH"
export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$VIRTUAL_ENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
# setup.bash of a colcon install reads unset variables; relax nounset around it.
case $- in *u*) _autocal_u=1; set +u ;; *) _autocal_u= ;; esac
# shellcheck disable=SC1091
source "$_autocal_root/install/setup.bash"
[ -n "$_autocal_u" ] && set -u
export RMW_IMPLEMENTATION=rmw_fastrtps_cpp
# The loopback-only profile, unless a lab profile was chosen (autocal lab-profile, AUTOCAL_DDS_PROFILE).
export FASTRTPS_DEFAULT_PROFILES_FILE="${AUTOCAL_DDS_PROFILE:-$_autocal_root/src/autocal/config/fastdds_localhost.xml}"
export FASTDDS_DEFAULT_PROFILES_FILE="$FASTRTPS_DEFAULT_PROFILES_FILE"
# Not ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST: with it rmw_fastrtps opens sockets on every
# interface despite the profile (seen with Jazzy's wheels); the profile alone keeps them on loopback.
unset ROS_AUTOMATIC_DISCOVERY_RANGE ROS_STATIC_PEERS
# A domain of this shell's own, unless the caller chose one: the first free one of 1..101 in a random
# order, held by a lock file for as long as this shell (or a process that inherited the lock) lives.
# Not above 101: a domain's DDS ports (7400 + 250 x domain + ...) then fall into Linux's ephemeral port
# range (32768..60999), where any process's outgoing socket may hold one; participants then went
# undiscovered (two rigs in domains 131 and 174: a node missing for a whole run, a goal's answer lost).
# ($$ % 100) gave two shells of one machine the same domain now and then, and a test's goals then
# reached the table node of another run's graph.
if [ -z "${ROS_DOMAIN_ID:-}" ]; then
    mkdir -p /tmp/autocal-domains
    for _autocal_d in $(shuf -i 1-101); do
        exec {_autocal_fd}>>"/tmp/autocal-domains/$_autocal_d.lock"
        if flock -n "$_autocal_fd"; then
            export ROS_DOMAIN_ID=$_autocal_d
            break
        fi
        exec {_autocal_fd}>&-
    done
    unset _autocal_d _autocal_fd
fi
export AUTOCAL_ROOT="$_autocal_root"
# The autocal command itself (ros2 run would find it in the same place).
export PATH="$_autocal_root/install/autocal/lib/autocal:$PATH"
unset _autocal_root _autocal_u
