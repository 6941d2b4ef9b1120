"""What the simulator, perception and the robot share, importing none of them: the in-scene
layout (:mod:`.layout`), the 21-landmark hand's topology (:mod:`.hand_topology`) and the MuJoCo
conventions the task scenes and the robot model agree on (:mod:`.mjcf`). Only numpy."""
