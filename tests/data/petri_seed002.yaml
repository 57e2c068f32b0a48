# Seed 002 (dual-arm peg-in-hole, Figs. 3-4): the insertion sequence with its two recovery
# cycles, S7 (re-orient after a wrong first classification, eq. 14, at most twice) and S8
# (centering during insertion, the second DNN's class choosing the move).
net: pih_seed002
uses:
  events: [skill.done, skill.failed]
  functions: [classify]
  actions: [move_max, move_min, orient, align, center]
places:
  s1_approach: {tokens: [{try: 0, adj: 0}], action: {name: move_max, params: {dir: "+y", f_max: 10}}}
  s2_orient: {action: {name: orient, params: {o: "=token.o"}}}
  s3_lateral: {action: {name: move_min, params: {dir: "-z", f_min: 5}}}
  s4_align: {action: align}
  s5_insert: {action: {name: move_max, params: {dir: "-y", f_max: 20}}}
  s7_reorient: {action: {name: orient, params: {o: "=token.o"}}}
  s8_adjust: {action: {name: center, params: {move: "=token.move"}}}
  inserted: {final: inserted}
  failed: {final: failed}
transitions:
  t1_contact:
    in: [s1_approach]
    out: [s2_orient]
    on: skill.done
    set: {o: "classify('dual_ft')"}        # the predicted class selects the orientation
  t1_timeout: {in: [s1_approach], out: [failed], after: 30}
  t2_oriented: {in: [s2_orient], out: [s3_lateral], on: skill.done}
  t3_lateral_contact: {in: [s3_lateral], out: [s4_align], on: skill.done, guard: "event.lateral"}
  t6_wrong_class:                          # eq. 14: o+1 on the first retry, o-1 on the second
    in: [s3_lateral]
    out: [s7_reorient]
    on: skill.done
    guard: "not event.lateral and token.try < 2"
    set: {try: "token.try + 1", o: "token.o + 1 if token.try == 0 else token.o - 2"}
  t6_give_up: {in: [s3_lateral], out: [failed], on: skill.done, guard: "not event.lateral and token.try >= 2"}
  t7_reoriented: {in: [s7_reorient], out: [s3_lateral], on: skill.done}
  t4_aligned: {in: [s4_align], out: [s5_insert], on: skill.done}
  t8_jammed:
    in: [s5_insert]
    out: [s8_adjust]
    on: skill.done
    priority: 1
    guard: "event.force > 20 and token.adj < 3"
    set: {adj: "token.adj + 1", move: "classify('center')"}
  t8_give_up: {in: [s5_insert], out: [failed], on: skill.done, guard: "event.force > 20 and token.adj >= 3"}
  t5_inserted: {in: [s5_insert], out: [inserted], on: skill.done, guard: "event.force <= 20"}
  t9_adjusted: {in: [s8_adjust], out: [s5_insert], on: skill.done}
  t_failed: {in: [s5_insert], out: [failed], on: skill.failed}
