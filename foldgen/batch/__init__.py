"""Batches of variants: sweeps, parallel and Dask executors, batch manifests."""
from foldgen.batch.report import summary_table, update_batch_manifest
from foldgen.batch.runner import Job, execute, plan_jobs, run_job

__all__ = ["Job", "execute", "plan_jobs", "run_job", "summary_table", "update_batch_manifest"]
