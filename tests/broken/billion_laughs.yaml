nkauto: 1
name: broken
world:
  terrain:
    generate: {size_m: [10, 10]}
  lander: {position_m: [0, 0], radius_m: 0.5}
  imaging_head: {height_m: 1.5}
  rover: {start: {position_m: [0.9, 0]}}
  tether: {budget_m: 30}
plugins: {rover: pymunk_world}
sites:
  A: {position_m: [2, 1]}
plan:
  - excursion: {sites: [A]}
description:
  a: &a ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]
  b: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a]
  c: &c [*b, *b, *b, *b, *b, *b, *b, *b, *b]
  d: &d [*c, *c, *c, *c, *c, *c, *c, *c, *c]
  e: &e [*d, *d, *d, *d, *d, *d, *d, *d, *d]
  f: &f [*e, *e, *e, *e, *e, *e, *e, *e, *e]
  g: &g [*f, *f, *f, *f, *f, *f, *f, *f, *f]
  h: &h [*g, *g, *g, *g, *g, *g, *g, *g, *g]
  i: &i [*h, *h, *h, *h, *h, *h, *h, *h, *h]
