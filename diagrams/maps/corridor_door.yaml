# corridor_door: written by make_maps.py (ROS map_server convention)
image: corridor_door.pgm
resolution: 0.02
origin: [0.0, 0.0, 0.0]
occupied_thresh: 0.65
free_thresh: 0.196
negate: 0
