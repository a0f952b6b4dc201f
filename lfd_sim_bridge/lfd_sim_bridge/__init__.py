"""PyBullet PR2 bridge publishing joint states and fiducial poses, demo recorder writing MCAP bags, bag player, scripted teacher."""
