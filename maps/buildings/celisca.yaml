name: CELISCA (sample)
floors:
- number: 2
  name: 2nd floor
  elevation: 0.0
  reference:
    x: 10.0
    y: 5.0
  origin_landmark: 2101
  landmarks:
  - {id: 2101, x: 0.0, y: 0.0, orientation: 0.0, height: 2.4}
  - {id: 2102, x: 1.5, y: 0.0, orientation: 90.0, height: 2.4}
  - {id: 2103, x: 3.0, y: 0.0, orientation: 180.0, height: 2.4}
  - {id: 2104, x: 4.667, y: 0.0, orientation: -90.0, height: 2.4}
  - {id: 2105, x: 6.333, y: 0.0, orientation: 0.0, height: 2.4}
  - {id: 2106, x: 8.0, y: 0.0, orientation: 90.0, height: 2.4}
  - {id: 2107, x: 10.0, y: 0.0, orientation: 180.0, height: 2.4}
  - {id: 2108, x: 12.0, y: 0.0, orientation: -90.0, height: 2.4}
  - {id: 2109, x: 14.0, y: 0.0, orientation: 0.0, height: 2.4}
  - {id: 2110, x: 15.667, y: 0.0, orientation: 90.0, height: 2.4}
  - {id: 2111, x: 17.333, y: 0.0, orientation: 180.0, height: 2.4}
  - {id: 2112, x: 19.0, y: 0.0, orientation: -90.0, height: 2.4}
  - {id: 2113, x: 21.0, y: 0.0, orientation: 0.0, height: 2.4}
  - {id: 2114, x: 23.0, y: 0.0, orientation: 90.0, height: 2.4}
  - {id: 2115, x: 25.0, y: 0.0, orientation: 180.0, height: 2.4}
  - {id: 2116, x: 3.0, y: -1.5, orientation: -90.0, height: 2.4}
  - {id: 2117, x: 3.0, y: 1.5, orientation: 0.0, height: 2.4}
  - {id: 2118, x: 8.0, y: 2.0, orientation: 90.0, height: 2.4}
  - {id: 2119, x: 8.0, y: -2.0, orientation: 180.0, height: 2.4}
  - {id: 2120, x: 14.0, y: 2.5, orientation: -90.0, height: 2.4}
  - {id: 2121, x: 14.0, y: 1.25, orientation: 0.0, height: 2.4}
  - {id: 2122, x: 14.0, y: -2.0, orientation: 90.0, height: 2.4}
  - {id: 2123, x: 19.0, y: 2.0, orientation: 180.0, height: 2.4}
  - {id: 2124, x: 19.0, y: -1.25, orientation: -90.0, height: 2.4}
  - {id: 2125, x: 19.0, y: -2.5, orientation: 0.0, height: 2.4}
  measurements:
  - {from_id: 2101, to_id: 2102, dx: 1.5, dy: 0.0}
  - {from_id: 2102, to_id: 2103, dx: 1.5, dy: 0.0}
  - {from_id: 2103, to_id: 2104, dx: 1.667, dy: 0.0}
  - {from_id: 2104, to_id: 2105, dx: 1.666, dy: 0.0}
  - {from_id: 2105, to_id: 2106, dx: 1.667, dy: 0.0}
  - {from_id: 2106, to_id: 2107, dx: 2.0, dy: 0.0}
  - {from_id: 2107, to_id: 2108, dx: 2.0, dy: 0.0}
  - {from_id: 2108, to_id: 2109, dx: 2.0, dy: 0.0}
  - {from_id: 2109, to_id: 2110, dx: 1.667, dy: 0.0}
  - {from_id: 2110, to_id: 2111, dx: 1.666, dy: 0.0}
  - {from_id: 2111, to_id: 2112, dx: 1.667, dy: 0.0}
  - {from_id: 2112, to_id: 2113, dx: 2.0, dy: 0.0}
  - {from_id: 2113, to_id: 2114, dx: 2.0, dy: 0.0}
  - {from_id: 2114, to_id: 2115, dx: 2.0, dy: 0.0}
  - {from_id: 2103, to_id: 2116, dx: 0.0, dy: -1.5}
  - {from_id: 2103, to_id: 2117, dx: 0.0, dy: 1.5}
  - {from_id: 2106, to_id: 2118, dx: 0.0, dy: 2.0}
  - {from_id: 2106, to_id: 2119, dx: 0.0, dy: -2.0}
  - {from_id: 2109, to_id: 2120, dx: 0.0, dy: 2.5}
  - {from_id: 2109, to_id: 2121, dx: 0.0, dy: 1.25}
  - {from_id: 2109, to_id: 2122, dx: 0.0, dy: -2.0}
  - {from_id: 2112, to_id: 2123, dx: 0.0, dy: 2.0}
  - {from_id: 2112, to_id: 2124, dx: 0.0, dy: -1.25}
  - {from_id: 2124, to_id: 2125, dx: 0.0, dy: -1.25}
  nodes:
  - {id: f2_k0, x: 0.0, y: 0.0, kind: key}
  - {id: f2_k1, x: 3.0, y: 0.0, kind: key}
  - {id: f2_k2, x: 8.0, y: 0.0, kind: key}
  - {id: f2_k3, x: 14.0, y: 0.0, kind: key}
  - {id: f2_k4, x: 19.0, y: 0.0, kind: key}
  - {id: f2_lift, x: 25.0, y: 0.0, kind: elevator_entry}
  - {id: f2_cabin, x: 26.5, y: 0.0, kind: cabin}
  - {id: ch_2a, x: 3.0, y: -1.5, kind: charger}
  - {id: ch_2b, x: 3.0, y: 1.5, kind: charger}
  - {id: st_sample_prep, x: 8.0, y: 2.0, kind: station}
  - {id: st_liquid_handler, x: 8.0, y: -2.0, kind: station}
  - {id: st_centrifuge, x: 14.0, y: 2.5, kind: station}
  - {id: st_incubator, x: 14.0, y: -2.0, kind: station}
  - {id: st_sealer, x: 19.0, y: 2.0, kind: station}
  - {id: st_storage, x: 19.0, y: -2.5, kind: station}
  paths:
  - {id: f2_backbone, kind: backbone, nodes: [f2_k0, f2_k1, f2_k2, f2_k3, f2_k4, f2_lift]}
  - {id: f2_sub_chargers, kind: subpath, nodes: [ch_2a, f2_k1, ch_2b]}
  - {id: f2_sub_prep, kind: subpath, nodes: [st_sample_prep, f2_k2, st_liquid_handler]}
  - {id: f2_sub_centrifuge, kind: subpath, nodes: [st_centrifuge, f2_k3, st_incubator]}
  - {id: f2_sub_sealer, kind: subpath, nodes: [st_sealer, f2_k4, st_storage]}
  - {id: f2_elevator, kind: elevator, nodes: [f2_lift, f2_cabin]}
  stations:
  - {id: ch_2a, name: Charger 2A, kind: charger, node: ch_2a, heading: -90.0}
  - {id: ch_2b, name: Charger 2B, kind: charger, node: ch_2b, heading: 90.0}
  - {id: st_sample_prep, name: Sample prep, kind: lab, node: st_sample_prep, heading: 90.0}
  - {id: st_liquid_handler, name: Liquid handler, kind: lab, node: st_liquid_handler, heading: -90.0}
  - {id: st_centrifuge, name: Centrifuge, kind: lab, node: st_centrifuge, heading: 90.0}
  - {id: st_incubator, name: Incubator, kind: lab, node: st_incubator, heading: -90.0}
  - {id: st_sealer, name: Plate sealer, kind: lab, node: st_sealer, heading: 90.0}
  - {id: st_storage, name: Plate storage, kind: lab, node: st_storage, heading: -90.0}
  doors:
  - {id: D2, path: f2_backbone, a: f2_k2, b: f2_k3, controller: '127.0.0.1:0'}
- number: 3
  name: 3rd floor
  elevation: 4.0
  reference:
    x: 12.0
    y: 5.0
  origin_landmark: 3101
  landmarks:
  - {id: 3101, x: 0.0, y: 0.0, orientation: 0.0, height: 2.4}
  - {id: 3102, x: 2.0, y: 0.0, orientation: 90.0, height: 2.4}
  - {id: 3103, x: 4.0, y: 0.0, orientation: 180.0, height: 2.4}
  - {id: 3104, x: 6.0, y: 0.0, orientation: -90.0, height: 2.4}
  - {id: 3105, x: 8.0, y: 0.0, orientation: 0.0, height: 2.4}
  - {id: 3106, x: 10.0, y: 0.0, orientation: 90.0, height: 2.4}
  - {id: 3107, x: 12.0, y: 0.0, orientation: 180.0, height: 2.4}
  - {id: 3108, x: 14.0, y: 0.0, orientation: -90.0, height: 2.4}
  - {id: 3109, x: 15.8, y: 0.0, orientation: 0.0, height: 2.4}
  - {id: 3110, x: 17.6, y: 0.0, orientation: 90.0, height: 2.4}
  - {id: 3111, x: 19.4, y: 0.0, orientation: 180.0, height: 2.4}
  - {id: 3112, x: 21.2, y: 0.0, orientation: -90.0, height: 2.4}
  - {id: 3113, x: 23.0, y: 0.0, orientation: 0.0, height: 2.4}
  - {id: 3114, x: 6.0, y: 2.0, orientation: 90.0, height: 2.4}
  - {id: 3115, x: 6.0, y: -2.0, orientation: 180.0, height: 2.4}
  - {id: 3116, x: 14.0, y: 2.0, orientation: -90.0, height: 2.4}
  - {id: 3117, x: 14.0, y: -1.25, orientation: 0.0, height: 2.4}
  - {id: 3118, x: 14.0, y: -2.5, orientation: 90.0, height: 2.4}
  measurements:
  - {from_id: 3101, to_id: 3102, dx: 2.0, dy: 0.0}
  - {from_id: 3102, to_id: 3103, dx: 2.0, dy: 0.0}
  - {from_id: 3103, to_id: 3104, dx: 2.0, dy: 0.0}
  - {from_id: 3104, to_id: 3105, dx: 2.0, dy: 0.0}
  - {from_id: 3105, to_id: 3106, dx: 2.0, dy: 0.0}
  - {from_id: 3106, to_id: 3107, dx: 2.0, dy: 0.0}
  - {from_id: 3107, to_id: 3108, dx: 2.0, dy: 0.0}
  - {from_id: 3108, to_id: 3109, dx: 1.8, dy: 0.0}
  - {from_id: 3109, to_id: 3110, dx: 1.8, dy: 0.0}
  - {from_id: 3110, to_id: 3111, dx: 1.8, dy: 0.0}
  - {from_id: 3111, to_id: 3112, dx: 1.8, dy: 0.0}
  - {from_id: 3112, to_id: 3113, dx: 1.8, dy: 0.0}
  - {from_id: 3104, to_id: 3114, dx: 0.0, dy: 2.0}
  - {from_id: 3104, to_id: 3115, dx: 0.0, dy: -2.0}
  - {from_id: 3108, to_id: 3116, dx: 0.0, dy: 2.0}
  - {from_id: 3108, to_id: 3117, dx: 0.0, dy: -1.25}
  - {from_id: 3117, to_id: 3118, dx: 0.0, dy: -1.25}
  nodes:
  - {id: f3_k0, x: 0.0, y: 0.0, kind: key}
  - {id: f3_k1, x: 6.0, y: 0.0, kind: key}
  - {id: f3_k2, x: 14.0, y: 0.0, kind: key}
  - {id: f3_lift, x: 23.0, y: 0.0, kind: elevator_entry}
  - {id: f3_cabin, x: 24.5, y: 0.0, kind: cabin}
  - {id: st_plate_reader, x: 6.0, y: 2.0, kind: station}
  - {id: st_lc_ms, x: 6.0, y: -2.0, kind: station}
  - {id: st_pcr, x: 14.0, y: 2.0, kind: station}
  - {id: st_archive, x: 14.0, y: -2.5, kind: station}
  paths:
  - {id: f3_backbone, kind: backbone, nodes: [f3_k0, f3_k1, f3_k2, f3_lift]}
  - {id: f3_sub_reader, kind: subpath, nodes: [st_plate_reader, f3_k1, st_lc_ms]}
  - {id: f3_sub_pcr, kind: subpath, nodes: [st_pcr, f3_k2, st_archive]}
  - {id: f3_elevator, kind: elevator, nodes: [f3_lift, f3_cabin]}
  stations:
  - {id: st_plate_reader, name: Plate reader, kind: lab, node: st_plate_reader, heading: 90.0}
  - {id: st_lc_ms, name: LC-MS, kind: lab, node: st_lc_ms, heading: -90.0}
  - {id: st_pcr, name: PCR cycler, kind: lab, node: st_pcr, heading: 90.0}
  - {id: st_archive, name: Sample archive, kind: lab, node: st_archive, heading: -90.0}
  doors: []
elevators:
- id: E1
  name: Main elevator
  entries:
    2: f2_lift
    3: f3_lift
  cabins:
    2: f2_cabin
    3: f3_cabin
  cabin_landmark: 1001
  cabin_landmark_orientation: 90.0
  cabin_landmark_clearance: 1.3
  cabin_depth: 1.5
  controller: 127.0.0.1:0
  travel_time_per_floor: 4.0
  door_time: 6.0
  button_labels:
    2: '2'
    3: '3'
  panel:
    labels:
      2: '2'
      3: '3'
    label_side: left
    button_shape: round
    reference_photo: null
