"""Why ORB recognises few CORe50 objects across sessions: how often a query's descriptors find the true object at all.

For the ``cross`` protocol with one learned view (what ``ocular bench accuracy --protocol cross --views 1`` runs,
same descriptors and cache), over every query of every split:

- ``nearest on the true object``: the share of a query's ORB descriptors whose nearest learned descriptor (exact
  Hamming search over every object, ``OrbIndex.knn``) belongs to the query's own object, against chance (one
  over the number of learned objects);
- ``true object scored 0``: the share of queries for which the recogniser's ORB ranking (``StoreIndex.rank_orb``,
  the tree's) gives the true object no score at all (none of its descriptors passed the distinctive-match test);
- the true object's rank under ORB: top-1 / top-3 / top-5.

``.venv/bin/python benchmarks/orb_cross_session.py [--dataset ../shared/data/core50] [--set SECTION.KEY=VALUE ...]``
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from ocular_skill.cli.bench_accuracy import apply_sets
from ocular_skill.config import OcularConfig
from ocular_skill.evaluation.accuracy import benchmark_config, learn_store
from ocular_skill.evaluation.accuracy_describe import default_cache, describe_dataset
from ocular_skill.evaluation.accuracy_splits import make_splits
from ocular_skill.evaluation.datasets.manifest import open_dataset
from ocular_skill.perception.pipeline import StoreIndex


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", type=Path, default=Path("../shared/data/core50"))
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    args = parser.parse_args()
    cfg = benchmark_config(apply_sets(OcularConfig(), args.set), 1)
    dataset = open_dataset(args.dataset)
    described, _ = describe_dataset(dataset, cfg, cache=default_cache())
    nearest_true, chance, unscored, ranks = [], [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for k, split in enumerate(make_splits(dataset, described, "cross", 1)):
            store = learn_store(Path(tmp) / f"store{k}", split.learn, described, cfg)
            index = StoreIndex(cfg)
            index.refresh(store)
            names = list(index.orb_index.objects)
            for i in split.queries:
                truth = dataset.samples[i].object
                f2d = described[i].f2d
                if truth not in names or len(f2d.orb) == 0:
                    continue
                d = index.orb_index.knn(f2d.orb.descriptors)[:, :, 0]  # (N, K) nearest per object
                nearest_true.append(float(np.mean(d.argmin(axis=1) == names.index(truth))))
                chance.append(1.0 / len(names))
                scores = dict(index.rank_orb(f2d).scores)
                unscored.append(scores.get(truth, 0.0) <= 0.0)
                order = sorted(scores, key=lambda n: (-scores[n], n))
                ranks.append(order.index(truth) + 1)
    r = np.array(ranks)
    print(f"{dataset.name} cross session, 1 view, {len(ranks)} queries with ORB descriptors")
    print(f"  nearest on the true object: {np.mean(nearest_true):.3f} of a query's descriptors "
          f"(chance {np.mean(chance):.3f})")
    print(f"  true object scored 0 by ORB: {np.mean(unscored):.2f} of the queries")
    print(f"  true object's rank under ORB: top-1 {np.mean(r <= 1):.2f}, top-3 {np.mean(r <= 3):.2f}, "
          f"top-5 {np.mean(r <= 5):.2f}")


if __name__ == "__main__":
    main()
