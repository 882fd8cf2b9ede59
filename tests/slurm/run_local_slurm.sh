#!/usr/bin/env bash
# The workflow on a real SLURM: a single-node cluster on this machine, the
# shipped profile (workflow/profiles/slurm), the demo's pair run there and
# locally with identical results, and each job's peak memory (SLURM
# accounting) against what its rule declares. It refuses to run beside
# daemons or a SLURM configuration of this machine's, and on exit stops every
# daemon it started by the id it recorded, and removes every file it wrote
# (its working folder too, unless the check failed: then it says where the logs are).
#
#   bash tests/slurm/run_local_slurm.sh          (as root, on Debian; installs slurm-wlm, munge,
#                                                 slurmdbd, mariadb-server and the executor plugin)
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/../.." && pwd)

for daemon in slurmctld slurmd slurmdbd munged mysqld mariadbd; do
  if pgrep -x "$daemon" >/dev/null 2>&1; then
    echo "refusing to run: $daemon is already running here (this check starts its own)" >&2
    exit 3
  fi
done
for f in /etc/slurm/slurm.conf /etc/slurm/slurmdbd.conf; do
  if [ -e "$f" ]; then
    echo "refusing to run: $f exists (this check writes its own there, and removes it afterwards)" >&2
    exit 3
  fi
done

WORK=$(mktemp -d /tmp/slurm-check.XXXXXX)
# Job steps find the configuration only at the default place: ours is there for the check alone.
export SLURM_CONF=/etc/slurm/slurm.conf
wrote=()     # the files this check wrote outside $WORK
pidfiles=()  # each daemon this check started, by the pid file it wrote

stop_all() {
  # in the reverse order of starting, each by its recorded id; never by name
  local status=$? k pid
  for (( k=${#pidfiles[@]}-1; k>=0; k-- )); do
    [ -s "${pidfiles[k]}" ] || continue
    pid=$(cat "${pidfiles[k]}")
    kill "$pid" 2>/dev/null || true
    for _ in $(seq 60); do kill -0 "$pid" 2>/dev/null || break; sleep 0.5; done
  done
  for f in "${wrote[@]}"; do rm -f "$f"; done
  if [ "$status" -eq 0 ]; then
    rm -rf "$WORK"  # both runs' results and the daemons' state: 0.4 GB a run
  else
    echo "the check failed; its runs and daemon logs are kept in $WORK" >&2
  fi
}
trap stop_all EXIT

if ! command -v slurmctld >/dev/null || ! command -v mariadb-install-db >/dev/null; then
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq slurm-wlm slurmdbd munge mariadb-server >/dev/null
fi
python3 -m pip install --quiet snakemake-executor-plugin-slurm

# The demo's own pair: its mesh capture onto its first mesh target (stages/datasets/sample_demo.py).
read -r CAPTURE TARGET < <(cd "$ROOT" && python3 -c \
  "from stages.datasets import sample_demo as d; print(d.CAPTURE, next(iter(d.TARGETS)))")
echo "pair: $CAPTURE onto $TARGET"

mkdir -p "$WORK"/{state,spool,log,munge,mysql} /etc/slurm /run/munge
chmod 755 "$WORK"  # munge and mysql reach their folders through it
chown munge:munge "$WORK/munge" /run/munge && chown mysql:mysql "$WORK/mysql" && chmod 755 "$WORK/munge"
# munged on its default socket (SLURM's clients look there alone; no other munged runs here), its
# pid, seed and log in $WORK
su -s /bin/sh munge -c "/usr/sbin/munged --pid-file=$WORK/munge/munged.pid \
  --seed-file=$WORK/munge/munged.seed --log-file=$WORK/munge/munged.log"
pidfiles+=("$WORK/munge/munged.pid")
wrote+=("$SLURM_CONF")
cat >"$SLURM_CONF" <<EOF
ClusterName=local
SlurmctldHost=localhost
SlurmUser=root
AuthType=auth/munge
StateSaveLocation=$WORK/state
SlurmdSpoolDir=$WORK/spool
SlurmctldPidFile=$WORK/slurmctld.pid
SlurmdPidFile=$WORK/slurmd.pid
SlurmctldLogFile=$WORK/log/slurmctld.log
SlurmdLogFile=$WORK/log/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
ReturnToService=2
MinJobAge=600
JobAcctGatherType=jobacct_gather/linux
JobAcctGatherFrequency=1
AccountingStorageType=accounting_storage/slurmdbd
AccountingStorageHost=localhost
NodeName=localhost NodeHostname=localhost CPUs=$(nproc) RealMemory=$(( $(free -m | awk '/Mem:/ {print $2}') - 2000 )) State=UNKNOWN
PartitionName=debug Nodes=localhost Default=YES MaxTime=INFINITE State=UP
EOF
wrote+=(/etc/slurm/slurmdbd.conf)
cat >/etc/slurm/slurmdbd.conf <<EOF
AuthType=auth/munge
DbdHost=localhost
SlurmUser=root
LogFile=$WORK/log/slurmdbd.log
PidFile=$WORK/slurmdbd.pid
StorageType=accounting_storage/mysql
StorageHost=127.0.0.1
StoragePort=3306
StorageUser=slurm_check
StoragePass=slurm-check
StorageLoc=slurm_check_db
EOF
chmod 600 /etc/slurm/slurmdbd.conf

# MariaDB on a data folder and socket of its own: no database of this machine's is touched
DB_SOCKET=$WORK/mysql/mysqld.sock
mariadb-install-db --user=mysql --datadir="$WORK/mysql/data" --auth-root-authentication-method=socket \
  >"$WORK/log/mysql-install.log" 2>&1
mysqld --user=mysql --datadir="$WORK/mysql/data" --socket="$DB_SOCKET" --pid-file="$WORK/mysql/mysqld.pid" \
  --port=3306 --bind-address=127.0.0.1 >"$WORK/log/mysql.log" 2>&1 &
pidfiles+=("$WORK/mysql/mysqld.pid")
for _ in $(seq 60); do mysqladmin --socket="$DB_SOCKET" -u root status >/dev/null 2>&1 && break; sleep 1; done
mysql --socket="$DB_SOCKET" -u root -e "CREATE DATABASE slurm_check_db; CREATE USER 'slurm_check'@'127.0.0.1' IDENTIFIED BY 'slurm-check'; CREATE USER 'slurm_check'@'localhost' IDENTIFIED BY 'slurm-check'; GRANT ALL ON slurm_check_db.* TO 'slurm_check'@'127.0.0.1'; GRANT ALL ON slurm_check_db.* TO 'slurm_check'@'localhost'; FLUSH PRIVILEGES;"
wait_for() {  # wait_for SECONDS DESCRIPTION COMMAND...: poll until the command succeeds, else fail
  local seconds=$1 what=$2; shift 2
  for _ in $(seq "$seconds"); do "$@" >"$WORK/log/wait.log" 2>&1 && return 0; sleep 1; done
  echo "$what did not come up; see $WORK/log. The last try ($*) said:" >&2
  cat "$WORK/log/wait.log" >&2; exit 1
}
slurmdbd
pidfiles+=("$WORK/slurmdbd.pid")
wait_for 20 slurmdbd sacctmgr -n list cluster
sacctmgr -i add cluster local >/dev/null 2>&1 || true
slurmctld
pidfiles+=("$WORK/slurmctld.pid")
wait_for 60 slurmctld scontrol ping
slurmd -N localhost
pidfiles+=("$WORK/slurmd.pid")
wait_for 60 "the compute node" bash -c "sinfo -h -o %T | grep -q idle"
echo "cluster up: $(sinfo -h -o '%P %D %T')"

# The demo pair, on SLURM and locally, in two working directories.
run() {
  snakemake -s "$ROOT/Snakefile" -d "$1" "${@:2}" --config "pairs=[{capture: $CAPTURE, target: $TARGET}]"
}
# A one-node cluster answers at once: poll it every 2 s (real clusters keep the gentler defaults).
# --cores: the node's own, so that a group of frame jobs asks for no more CPUs than it has (stacked in
# series beyond; a real cluster's nodes hold the profile's groups of four)
run "$WORK/cluster" --profile "$ROOT/workflow/profiles/slurm" --slurm-no-account --jobs 4 --cores "$(nproc)" \
  --slurm-init-seconds-before-status-checks 2 --seconds-between-status-checks 2
run "$WORK/local" --cores 2

python3 - "$WORK" <<'EOF'
import subprocess, sys
from pathlib import Path
sys.path.insert(0, str(Path(sys.argv[0]).resolve().parent))
work = Path(sys.argv[1])
sys.path.insert(0, str(work))
import numpy as np
from stages.core.mesh_image_file import read_exr

def files(root):
    out = {}
    for p in sorted((root / "results").rglob("*")):
        if p.is_file() and "logs" not in p.parts:
            data = p.read_bytes()
            if p.suffix == ".exr":  # EXR headers carry the write time
                xyz, covered, _ = read_exr(p)
                data = xyz.tobytes() + covered.tobytes()
            if "timing" in p.parts or p.name in ("evaluation.md", "evaluation.html"):
                data = b""  # measured solve times (and the tables that show them): present in both, not equal
            out[str(p.relative_to(root))] = data
    return out

cluster, local = files(work / "cluster"), files(work / "local")
assert cluster.keys() == local.keys(), sorted(set(cluster) ^ set(local))
different = [k for k in cluster if cluster[k] != local[k]]
assert not different, different
print(f"SLURM and local results identical: {len(cluster)} files")

def mb(text):
    text = text.strip()
    if not text:
        return 0.0
    factor = {"K": 1 / 1024, "M": 1, "G": 1024}.get(text[-1], 1 / 2**20)
    return float(text.rstrip("KMGc n")) * factor

rows = subprocess.run(["sacct", "-n", "-P", "--format=JobID,JobName,ReqMem,MaxRSS,State"],
                      capture_output=True, text=True, check=True).stdout.splitlines()
jobs, worst = {}, 0.0
for row in rows:
    job_id, name, req, rss, state = row.split("|")
    base = job_id.split(".")[0]
    jobs.setdefault(base, {"req": 0.0, "rss": 0.0})
    if req:
        jobs[base]["req"] = max(jobs[base]["req"], mb(req))
    jobs[base]["rss"] = max(jobs[base]["rss"], mb(rss))
over = {j: v for j, v in jobs.items() if v["req"] and v["rss"] > v["req"]}
for j, v in jobs.items():
    if v["req"]:
        worst = max(worst, v["rss"] / v["req"])
print(f"{len(jobs)} SLURM jobs; peak memory at most {100 * worst:.0f} % of what each requested")
assert not over, over
EOF
echo "SLURM check passed"
