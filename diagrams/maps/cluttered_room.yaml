# cluttered_room: written by make_maps.py (ROS map_server convention)
image: cluttered_room.png
resolution: 0.05
origin: [0.0, 0.0, 0.0]
occupied_thresh: 0.65
free_thresh: 0.196
negate: 0
