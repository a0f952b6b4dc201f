# Source this file (bash or zsh) to use lfd and every `ros2` command from your own shell:
#
#     source tools/env.bash
#
# It sets what `.venv/bin/lfd` and the tests use (tools/overlay.py, one definition): .venv/bin
# first on PATH, the venv AND the colcon install space on AMENT_PREFIX_PATH (the ROS packages of
# the PyPI wheels, geometry_msgs, std_msgs, ..., live in the venv; `source install/setup.bash`
# alone leaves them out, so `ros2 interface show lfd_msgs/...` fails with "Unknown package
# 'geometry_msgs'"), CMAKE_PREFIX_PATH, PYTHONPATH, the install space's library folder, and
# RMW_IMPLEMENTATION=rmw_fastrtps_cpp unless set. Run tools/setup.sh (or ./lfd) once before.
if [ -n "${BASH_SOURCE[0]:-}" ]; then _lfd_env_file="${BASH_SOURCE[0]}"; elif [ -n "${ZSH_VERSION:-}" ]; then _lfd_env_file="${(%):-%x}"; else _lfd_env_file="$0"; fi
_lfd_root="$(cd "$(dirname "$_lfd_env_file")/.." && pwd)"
if [ ! -x "$_lfd_root/.venv/bin/python" ] || [ ! -f "$_lfd_root/install/setup.bash" ]; then
  echo "tools/env.bash: $_lfd_root is not set up yet: run $_lfd_root/tools/setup.sh first" >&2
  unset _lfd_root _lfd_env_file
  return 1 2>/dev/null || exit 1
fi
_lfd_exports="$("$_lfd_root/.venv/bin/python" -S "$_lfd_root/tools/overlay.py" "$_lfd_root")" || {
  echo "tools/env.bash: could not compute the environment" >&2; unset _lfd_root _lfd_env_file; return 1 2>/dev/null || exit 1; }
eval "$_lfd_exports"
unset _lfd_root _lfd_env_file _lfd_exports
