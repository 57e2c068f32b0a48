# Seed 002's S8 (Fig. 4, Table 1): while the insertion jams, let the centering classifier pick
# a small correcting move (+x, -x, +y, -y, or insert: keep inserting) and insert again, at most
# six times. Runs as the subnet of pih_insert's place s8_adjust; the token that enters carries
# the attempt counter `adj`. Outcomes: `centered` (inserted) or `gave_up`.
net: pih_recovery
uses:
  events: [skill.done, skill.failed]
  functions: [classify]
  actions: [settle, center_step, insert]
places:
  r0_settle: {tokens: 1, action: settle}
  r1_center: {action: {name: center_step, params: {move: "=token.move"}}}
  r2_insert: {action: insert}
  centered: {final: centered}
  gave_up: {final: gave_up}
transitions:
  r_classified:
    in: [r0_settle]
    out: [r1_center]
    on: skill.done
    guard: "token.adj < 6"
    set: {move: "classify('centering', event.wrench)", adj: "token.adj + 1"}
  r_exhausted: {in: [r0_settle], out: [gave_up], on: skill.done, guard: "token.adj >= 6"}
  r_stepped: {in: [r1_center], out: [r2_insert], on: skill.done}
  r_in: {in: [r2_insert], out: [centered], on: skill.done, guard: "event.inserted"}
  r_jam: {in: [r2_insert], out: [r0_settle], on: skill.done, guard: "not event.inserted"}
  r_f0: {in: [r0_settle], out: [gave_up], on: skill.failed}
  r_f1: {in: [r1_center], out: [gave_up], on: skill.failed}
  r_f2: {in: [r2_insert], out: [gave_up], on: skill.failed}
