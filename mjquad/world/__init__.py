"""Assembly of what an environment flies, below the backends and above the task's array math.

specs          the registry of env IDs (EnvSpec: family, version, scene, tracks or generator)
task_world     a scene, its tracks and the platform loaded into a TaskWorld
tracks         tracks made ready to fly: scene found, guiding path planned and checked
forest_random  the bank of procedural forest variants (MjQuad-ForestRandom)
mixed_random   the banks of procedural mixed worlds (MjQuad-MixedRandom, MjQuad-MixedTurns,
               MjQuad-MixedIndoor, MjQuad-MixedHallways)
"""
