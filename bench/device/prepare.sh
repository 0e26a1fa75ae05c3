# Sourced on the GPU machine by measure.sh and harness.sh: unpacks the snapshot of bench/device/snapshot.sh
# (carried as .dev/gpu/snap) into /tmp/src, installs its wheel into /tmp/sky beside the carried site
# packages (/tmp/site, ../shared/device/pack-gpu-site.sh) and starts the log $OUT/$LOG with the machine.
export PYTHONUNBUFFERED=1 MPLCONFIGDIR=/tmp/mpl SKYCACHE_KERNEL_CACHE=/tmp/kc
if [ ! -f /tmp/src/COMMIT ] || ! cmp -s <(xz -dc .dev/gpu/snap/src.tar.xz | tar xO ./COMMIT) /tmp/src/COMMIT; then
  rm -rf /tmp/src /tmp/sky && mkdir -p /tmp/src && xz -dc .dev/gpu/snap/src.tar.xz | tar x -C /tmp/src
  python3 -m pip install -q --no-deps --no-index --no-compile --target /tmp/sky .dev/gpu/snap/skycache-*.whl || exit 9
fi
export PYTHONPATH=/tmp/sky:/tmp/site
L=$OUT/$LOG
cd /tmp/src
t0=$(date +%s)
el() { echo "=== [$(( $(date +%s) - t0 )) s] $* (load $(cut -d' ' -f1 /proc/loadavg))" | tee -a "$L"; }
{ echo "commit $(cat COMMIT)"; nvidia-smi --query-gpu=name,driver_version,clocks.max.sm,memory.total --format=csv
  lscpu | grep -E 'Model name|^CPU\(s\)'; } | tee -a "$L"
