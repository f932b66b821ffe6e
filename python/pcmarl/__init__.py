"""pcmarl: the Rust Multi-agent Particle Environment from Python.

``pcmarl.mpe`` holds PettingZoo environments that reproduce mpe2 1.1.1 module for module
(``from pcmarl.mpe import simple_spread_v3``) and :class:`pcmarl.mpe.VecEnv`, a vectorised batch
API stepped in Rust with the interpreter released.

:class:`pcmarl.Trainer` trains MADDPG-PC, MADDPG, DDPG or MATD3 on any PettingZoo
``ParallelEnv`` with the Rust learner (``docs/python-training.md``); :func:`pcmarl.load_policy`
acts with a trained run's actors.
"""

__version__ = "0.1.0"

from pcmarl._trainer import Policy, Trainer, TrainResult, load_policy

__all__ = ["Policy", "Trainer", "TrainResult", "load_policy", "__version__"]
