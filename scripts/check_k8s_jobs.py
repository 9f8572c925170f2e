#!/usr/bin/env python3
"""Checks Kubernetes Job manifests against the official client's API models, offline.

    python scripts/check_k8s_jobs.py JOBS.yaml

Each document is read into the `kubernetes` client's V1Job model and written back: a field the
model does not know is dropped there, and a required field that is missing is an error. Exits 1
naming every such field; else prints the documents as one JSON list (for tests/region_cluster.rs).
"""

import json
import sys

import yaml
from kubernetes import client


def dropped(a, b, path=""):
    """Paths of `a` that the round trip `b` lost or changed."""
    if isinstance(a, dict):
        return [p for k in a for p in ([f"{path}.{k}"] if k not in b else dropped(a[k], b[k], f"{path}.{k}"))]
    if isinstance(a, list):
        return [p for i, (x, y) in enumerate(zip(a, b)) for p in dropped(x, y, f"{path}[{i}]")]
    return [] if str(a) == str(b) else [f"{path} ({a!r} became {b!r})"]


def main():
    api = client.ApiClient()
    docs = [d for d in yaml.safe_load_all(open(sys.argv[1])) if d]
    bad = []
    for d in docs:
        name = d.get("metadata", {}).get("name", "?")
        if d.get("kind") != "Job":
            bad.append(f"{name}: kind {d.get('kind')!r}, not Job")
            continue
        try:
            back = api.sanitize_for_serialization(api.deserialize(json.dumps(d), "V1Job", "application/json"))
        except ValueError as e:
            bad.append(f"{name}: {e}")
            continue
        bad += [f"{name}: unknown field {p}" for p in dropped(d, back)]
    if bad:
        sys.exit("check_k8s_jobs: " + "; ".join(bad))
    print(json.dumps(docs))


if __name__ == "__main__":
    main()
