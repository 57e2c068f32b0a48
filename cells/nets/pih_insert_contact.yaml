# Seed 002's peg-in-hole sequence (Fig. 1, Fig. 3) with its recovery loops (Fig. 4), as
# pih_insert.yaml, except how S5 ends: the insertion skill (`insert_to_bottom`) aims 14.5 mm
# past the hole's bottom, so no travel threshold ends it; the streamed contact state does
# (issue 17, seed 004): t5_full_insertion fires once the cell's `contact` stream (a sequence
# model on the wrist F/T) has said `full_insertion` without a break for `after: 0.02` of the
# engine's clock (it moves in the sim's 10 ms steps: two ticks in a row at least). Beside S5 a
# watcher token sits in s5_watch, moved to s5_full while the stream says so and back when it
# stops, so that a burst of a few ms during the slide (measured offline on held-out cycles:
# up to 4 ms) does not end the insertion. Should the stream never say so, the skill presses on
# the bottom until its jam force and S8 takes over (t8_jammed), as before. Every way out of S5
# takes the watcher token with it, wherever it is (the `_seen` twins).
#   S1 frontal contact, S2 orientation toward the hole, S3 lateral search, S4 re-orientation,
#   S5 insertion; S7 retries the orientation with the neighbouring class (eq. 14, at most
#   twice); S8 (the `recovery` subnet) centres the peg while the insertion jams.
# Skills are the cell file's instances (approach, settle, tilt, lateral, align, insert...);
# the classifier instance `orientation` answers the error class 0..7 (Table 5: class * 45 deg).
net: pih_insert_contact
uses:                               # what the host provides (the controller does; see docs/cells.md)
  events: [skill.done, skill.failed]
  functions: [classify, state]
  actions: [approach, settle, tilt, lateral, align, insert_to_bottom]
places:
  s1_approach: {tokens: [{try: 0, adj: 0}], action: approach}
  s1_settle: {action: settle}
  s2_orient: {action: {name: tilt, params: {direction_class: "=token.o"}}}
  s3_lateral: {action: {name: lateral, params: {direction_class: "=token.o"}}}
  s7_reorient: {action: {name: tilt, params: {direction_class: "=token.o"}}}
  s4_align: {action: align}
  s5_insert: {action: insert_to_bottom}
  s5_watch: {}                      # S5 runs, the stream does not say full_insertion
  s5_full: {}                       # ... it does, since the token came here
  s8_adjust: {subnet: recovery}
  inserted: {final: success}
  failed: {final: failed}
transitions:
  t1_contact: {in: [s1_approach], out: [s1_settle], on: skill.done, guard: "event.contact"}
  t1_no_contact: {in: [s1_approach], out: [failed], on: skill.done, guard: "not event.contact"}
  t1_classified:                      # the predicted class selects the orientation (Table 5)
    in: [s1_settle]
    out: [s2_orient]
    on: skill.done
    set: {o: "classify('orientation', event.wrench)"}
  t2_oriented: {in: [s2_orient], out: [s3_lateral], on: skill.done}
  t3_found: {in: [s3_lateral], out: [s4_align], on: skill.done, guard: "event.found"}
  t6_wrong_class:                     # eq. 14: o + 1 on the first retry, o - 1 on the second
    in: [s3_lateral]
    out: [s7_reorient]
    on: skill.done
    guard: "not event.found and token.try < 2"
    set: {try: "token.try + 1", o: "(token.o + 1) % 8 if token.try == 0 else (token.o + 6) % 8"}
  t6_give_up: {in: [s3_lateral], out: [failed], on: skill.done, guard: "not event.found and token.try >= 2"}
  t7_reoriented: {in: [s7_reorient], out: [s3_lateral], on: skill.done}
  t4_aligned: {in: [s4_align], out: [s5_insert, s5_watch], on: skill.done}
  # the stream's state ends the insertion (immediate transitions: checked at every tick)
  t5_says_full: {in: [s5_watch], out: [s5_full], guard: "state('contact') == 'full_insertion'"}
  t5_says_other: {in: [s5_full], out: [s5_watch], guard: "state('contact') != 'full_insertion'"}
  t5_full_insertion:                  # 20 ms of the engine's clock in s5_full without a break
    in: [s5_insert, s5_full]
    out: [inserted]
    after: 0.02
    guard: "state('contact') == 'full_insertion'"
    priority: 1
  t5_inserted: {in: [s5_insert, s5_watch], out: [inserted], on: skill.done, guard: "event.inserted"}
  t5_inserted_seen: {in: [s5_insert, s5_full], out: [inserted], on: skill.done, guard: "event.inserted"}
  t8_jammed: {in: [s5_insert, s5_watch], out: [s8_adjust], on: skill.done, guard: "not event.inserted"}
  t8_jammed_seen: {in: [s5_insert, s5_full], out: [s8_adjust], on: skill.done, guard: "not event.inserted"}
  t9_centered: {in: [s8_adjust], out: [inserted], on: centered}
  t9_gave_up: {in: [s8_adjust], out: [failed], on: gave_up}
  # a skill that fails (the driver refused a command, a motion timed out) ends the cycle
  f1: {in: [s1_approach], out: [failed], on: skill.failed}
  f1b: {in: [s1_settle], out: [failed], on: skill.failed}
  f2: {in: [s2_orient], out: [failed], on: skill.failed}
  f3: {in: [s3_lateral], out: [failed], on: skill.failed}
  f7: {in: [s7_reorient], out: [failed], on: skill.failed}
  f4: {in: [s4_align], out: [failed], on: skill.failed}
  f5: {in: [s5_insert, s5_watch], out: [failed], on: skill.failed}
  f5_seen: {in: [s5_insert, s5_full], out: [failed], on: skill.failed}
subnets:
  recovery: {file: pih_recovery.yaml}
