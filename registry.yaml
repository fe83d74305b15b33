# rlseg registry: the label space, the categories with their segmenter plugins, the scenes
# of the experiments, and the defaults of every run. Validated on load; see README.md.

dataset:
  name: nyuv2-40
  # Class k is line k of this list (1-based); 0 = unlabelled. Gupta et al.'s 40 NYUv2 classes.
  classes: [wall, floor, cabinet, bed, chair, sofa, table, door, window, bookshelf,
            picture, counter, blinds, desk, shelves, curtain, dresser, pillow, mirror, floor mat,
            clothes, ceiling, books, refridgerator, television, paper, towel, shower curtain, box, whiteboard,
            person, night stand, toilet, sink, lamp, bathtub, bag, otherstructure, otherfurniture, otherprop]

# Laid first, always in this order, before any object of a policy.
background: [wall, floor, ceiling]

# Each category is one independent binary object/background segmenter. `segmenter` names a
# registered segmenter plugin; `params` override that plugin's defaults for this category
# (the ceiling also sees the region's place in the room as context; docs/measured_choices.md).
categories:
  wall:           {class: wall, segmenter: boosted_crf}
  floor:          {class: floor, segmenter: boosted_crf}
  ceiling:        {class: ceiling, segmenter: boosted_crf,
                   params: {context: [vertical, vertical_ring, room]}}
  cabinet:        {class: cabinet, segmenter: boosted_crf}
  bed:            {class: bed, segmenter: boosted_crf}
  chair:          {class: chair, segmenter: boosted_crf}
  sofa:           {class: sofa, segmenter: boosted_crf}
  table:          {class: table, segmenter: boosted_crf}
  bookshelf:      {class: bookshelf, segmenter: boosted_crf}
  counter:        {class: counter, segmenter: boosted_crf}
  desk:           {class: desk, segmenter: boosted_crf}
  shelves:        {class: shelves, segmenter: boosted_crf}
  curtain:        {class: curtain, segmenter: boosted_crf}
  dresser:        {class: dresser, segmenter: boosted_crf}
  pillow:         {class: pillow, segmenter: boosted_crf}
  clothes:        {class: clothes, segmenter: boosted_crf}
  books:          {class: books, segmenter: boosted_crf}
  refridgerator:  {class: refridgerator, segmenter: boosted_crf}
  television:     {class: television, segmenter: boosted_crf}
  towel:          {class: towel, segmenter: boosted_crf}
  shower curtain: {class: shower curtain, segmenter: boosted_crf}
  box:            {class: box, segmenter: boosted_crf}
  person:         {class: person, segmenter: boosted_crf}
  night stand:    {class: night stand, segmenter: boosted_crf}
  toilet:         {class: toilet, segmenter: boosted_crf}
  sink:           {class: sink, segmenter: boosted_crf}
  lamp:           {class: lamp, segmenter: boosted_crf}
  bathtub:        {class: bathtub, segmenter: boosted_crf}
  bag:            {class: bag, segmenter: boosted_crf}
  # The other NYUv2 classes, so that `--labels all` can make a 40-class map. otherprop has no
  # labelled pixel in the train split (it is merged with unlabelled there), so training skips it.
  door:           {class: door, segmenter: boosted_crf}
  window:         {class: window, segmenter: boosted_crf}
  picture:        {class: picture, segmenter: boosted_crf}
  blinds:         {class: blinds, segmenter: boosted_crf}
  mirror:         {class: mirror, segmenter: boosted_crf}
  floor mat:      {class: floor mat, segmenter: boosted_crf}
  paper:          {class: paper, segmenter: boosted_crf}
  whiteboard:     {class: whiteboard, segmenter: boosted_crf}
  otherstructure: {class: otherstructure, segmenter: boosted_crf}
  otherfurniture: {class: otherfurniture, segmenter: boosted_crf}
  otherprop:      {class: otherprop, segmenter: boosted_crf}

# The 9 most frequent objects of each scene, in the paper's order (its scene table).
scenes:
  bathroom:    [cabinet, toilet, sink, counter, towel, bathtub, shower curtain, bag, shelves]
  bedroom:     [bed, pillow, lamp, night stand, dresser, box, clothes, chair, books]
  bookstore:   [bookshelf, shelves, books, clothes, box, cabinet, table, lamp, desk]
  classroom:   [chair, table, cabinet, desk, shelves, box, person, books, bag]
  dining_room: [chair, table, cabinet, bag, sofa, counter, lamp, curtain, shelves]
  home_office: [chair, bookshelf, table, desk, books, sofa, cabinet, bag, lamp]
  kitchen:     [cabinet, counter, sink, chair, bag, refridgerator, table, towel, box]
  living_room: [sofa, table, chair, cabinet, pillow, lamp, bag, television, books]
  office:      [chair, cabinet, box, desk, table, shelves, counter, books, bag]

defaults:
  superpixelizer: variegated
  superpixelizer_params: {}
  # Parameters of every category's segmenter over the plugin's own defaults (the shipped
  # models'; docs/measured_choices.md says how each was chosen), e.g. {classifier: adaboost}.
  segmenter_params: {}
  feature_blocks: [colour, texture, local_pattern, geometry, surface_shape, perspective]
  # Parameters of a feature block by its name, e.g. {texture: {n_orientations: 4}}.
  feature_block_params: {}
  policy: lspi
  # Settings of a policy by its name, over the policy's own defaults, e.g.
  # {lspi: {gamma: 0.9, ridge: 0.01}}; `rlseg reproduce` and `rlseg train-policy` learn with them.
  policy_params: {}
  seed: 0
  models_dir: models
  cache_dir: .rlseg_cache

plugins:
  # Plugin (entry-point) names never to load; $RLSEG_BLOCK_PLUGINS adds more.
  block: []
