# Contracted by spdnnc from: net1, net2, net3, net4, net5, net6, net7, net8
name: merged
input: {channels: 1, height: 80, width: 264}
layers:
  - {id: A, label: 3C, distance: 1, from: [input], filters: 16, batch_norm: true, activation: relu}
  - {id: B, label: 3C, distance: 2, from: [A], filters: 16, batch_norm: true, activation: relu}
  - {id: C, label: 3C2P, distance: 2, from: [{id: A, pool: max}], filters: 16, batch_norm: true, activation: relu}
  - {id: D, label: 3C4P, distance: 2, from: [{id: A, pool: max}], filters: 16, batch_norm: true, activation: relu}
  - {id: E, label: 3C8P, distance: 2, from: [{id: A, pool: max}], filters: 16, batch_norm: true, activation: relu}
  - {id: F, label: 3C, distance: 3, from: [B], filters: 16, batch_norm: true, activation: relu}
  - {id: G, label: 3C2P, distance: 3, from: [C], filters: 16, batch_norm: true, activation: relu}
  - {id: H, label: 3C4P, distance: 3, from: [D], filters: 16, batch_norm: true, activation: relu}
  - {id: I, label: 3C8P, distance: 3, from: [E], filters: 16, batch_norm: true, activation: relu}
  - {id: J, label: 3C, distance: 4, from: [F], filters: 16, batch_norm: true, activation: relu}
  - {id: K, label: 3C2P, distance: 4, from: [G], filters: 16, batch_norm: true, activation: relu}
  - {id: L, label: 3C4P, distance: 4, from: [H], filters: 16, batch_norm: true, activation: relu}
  - {id: M, label: 3C8P, distance: 4, from: [I], filters: 16, batch_norm: true, activation: relu}
  - {id: N, label: 3C, distance: 5, from: [J, {id: K, unpool: repeat}, {id: L, unpool: repeat}, {id: M, unpool: repeat}], filters: 16, batch_norm: true, activation: relu}
  - {id: O, label: 3C8P, distance: 5, from: [{id: J, pool: max}, {id: K, pool: max}, {id: L, pool: max}, M], filters: 16, batch_norm: true, activation: relu}
  - {id: P, label: 3C, distance: 6, from: [N], filters: 16, batch_norm: true, activation: relu}
  - {id: Q, label: 3C8P, distance: 6, from: [O], filters: 16, batch_norm: true, activation: relu}
  - {id: R, label: 3C, distance: 7, from: [P], filters: 16, batch_norm: true, activation: relu}
  - {id: S, label: 30F, distance: 7, from: [Q], activation: relu, dropout: 0.5}
  - {id: T, label: 5280F, distance: 8, from: [S], activation: relu, dropout: 0.5}
  - {id: U, label: 3C8P, distance: 9, from: [T], filters: 16, batch_norm: true, activation: relu}
  - {id: V, label: 3C, distance: 10, from: [{id: U, unpool: repeat}], filters: 16, batch_norm: true, activation: relu}
output: {label: 3C, from: [R, V], filters: 1, batch_norm: false, activation: sigmoid}
