"""The simulated cell: world, robot, camera, parcels, pick primitive."""
