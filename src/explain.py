"""Print where each value of a composed config came from: every config file and command-line override that
sets it, in Hydra's composition order, the winner last.

    python src/explain.py loss.alpha                                     # conf/train.yaml
    python src/explain.py loss.alpha experiment=minklocpp preset=converged loss.alpha=0.7
    python src/explain.py data.loader -cn eval                           # a prefix; another entry config
    python src/train.py --explain loss.alpha preset=sweep                # the same, from the training script
"""

import sys

import minklocpp.resolvers  # noqa: F401  (config resolvers, for the resolved values)
from minklocpp.tasks.explain import main

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
