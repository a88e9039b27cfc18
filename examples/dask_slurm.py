"""Run demcal's solver runs on a SLURM cluster: each Dask worker is one batch job (dask-jobqueue).

On the cluster's login node, in the environment where demcal is installed (the same path on every
node, the study folder on a shared filesystem):

    python examples/dask_slurm.py --jobs 20 --queue normal --walltime 04:00:00
    # prints: scheduler tcp://10.1.2.3:8786 -- leave this running, then in another shell:
    demcal calibrate STUDY --scheduler tcp://10.1.2.3:8786
    demcal batch STUDY --table points.csv --scheduler tcp://10.1.2.3:8786

`--print-job-script` prints the sbatch script without submitting anything (works anywhere).
PBS: replace SLURMCluster by dask_jobqueue.PBSCluster (same arguments, `resource_spec` for -l).
Each job runs one single-threaded worker: one solver run at a time per allocated core, as on a
workstation. The scheduler listens on the login node's address: restrict it with --interface (e.g. ib0).
"""
import argparse
import time

from dask_jobqueue import SLURMCluster


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--jobs", type=int, default=4, help="SLURM jobs = Dask workers = solver runs at once")
    p.add_argument("--queue", default=None, help="SLURM partition")
    p.add_argument("--account", default=None)
    p.add_argument("--walltime", default="02:00:00")
    p.add_argument("--memory", default="2GB", help="per job (one solver run)")
    p.add_argument("--interface", default=None, help="network interface of the scheduler and workers, e.g. ib0")
    p.add_argument("--print-job-script", action="store_true")
    args = p.parse_args()
    cluster = SLURMCluster(cores=1, processes=1, memory=args.memory, walltime=args.walltime, queue=args.queue,
                           account=args.account, interface=args.interface,
                           job_script_prologue=["export OMP_NUM_THREADS=1"],
                           scheduler_options={"dashboard_address": None})
    if args.print_job_script:
        print(cluster.job_script())
        cluster.close()
        return
    cluster.scale(jobs=args.jobs)
    print(f"scheduler {cluster.scheduler_address} -- {args.jobs} jobs submitted; Ctrl-C to stop them", flush=True)
    try:
        while True:
            time.sleep(60)
    except KeyboardInterrupt:
        cluster.close()


if __name__ == "__main__":
    main()
