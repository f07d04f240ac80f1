# Sourced by the benchmark scripts: `machine_info AOKIT` prints when, on what and with which aokit
# a run was made (the first lines of each run's machine.txt).
machine_info() {
  date -u +%Y-%m-%dT%H:%MZ
  grep -m1 "model name" /proc/cpuinfo
  # Family and model tell the microarchitecture apart where the name does not (every AMD EPYC
  # under KVM is "AMD EPYC"); aokit's packet kernel is picked by the vector extensions.
  grep -m2 -E "^(cpu family|model)[[:space:]]" /proc/cpuinfo | tr -s '\t ' ' ' | paste -sd';'
  echo "vector extensions: $(grep -m1 -owE 'avx2|fma|avx512f|avx512dq|bmi2' /proc/cpuinfo | sort -u | paste -sd' ')"
  echo "cores: $(nproc)"
  "$1" --version
}
