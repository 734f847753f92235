# shelf_aisle: written by make_maps.py (box list)
bounds: [0.0, 0.0, 6.0, 6.1]
boxes:
  - {center: [1.75, 2.6], size: [3.5, 4.4]}
  - {center: [5.1, 2.0], size: [1.8, 4.0]}
  - {center: [2.9, 5.95], size: [5.8, 0.3]}
  - {center: [0.25, 5.2], size: [0.5, 0.8]}
