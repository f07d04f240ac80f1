# Sourced by the benchmark scripts: `machine_info AOKIT` prints when, on what and with which aokit
# a run was made (the first lines of each run's machine.txt).
machine_info() {
  date -u +%Y-%m-%dT%H:%MZ
  grep -m1 "model name" /proc/cpuinfo
  echo "cores: $(nproc)"
  "$1" --version
}
