"""pcmarl: the Rust Multi-agent Particle Environment from Python.

``pcmarl.mpe`` holds PettingZoo environments that reproduce mpe2 1.1.1 module for module
(``from pcmarl.mpe import simple_spread_v3``) and :class:`pcmarl.mpe.VecEnv`, a vectorised batch
API stepped in Rust with the interpreter released.
"""

__version__ = "0.1.0"
