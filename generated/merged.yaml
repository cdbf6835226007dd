# Contracted by spdnnc from: net1, net2, net3, net4, net5, net6, net7, net8
name: merged
input: {channels: 1, height: 80, width: 264}
layers:
  - {id: A, label: 3C, distance: 1, from: [input], filters: 16, batch_norm: true, activation: relu, networks: [{network: net1, layer: 1}, {network: net2, layer: 1}, {network: net3, layer: 1}, {network: net4, layer: 1}, {network: net5, layer: 1}, {network: net6, layer: 1}, {network: net7, layer: 1}, {network: net8, layer: 1}]}
  - {id: B, label: 3C, distance: 2, from: [A], filters: 16, batch_norm: true, activation: relu, networks: [{network: net1, layer: 2}, {network: net5, layer: 2}]}
  - {id: C, label: 3C2P, distance: 2, from: [{id: A, pool: max}], filters: 16, batch_norm: true, activation: relu, networks: [{network: net2, layer: 2}, {network: net6, layer: 2}]}
  - {id: D, label: 3C4P, distance: 2, from: [{id: A, pool: max}], filters: 16, batch_norm: true, activation: relu, networks: [{network: net3, layer: 2}, {network: net7, layer: 2}]}
  - {id: E, label: 3C8P, distance: 2, from: [{id: A, pool: max}], filters: 16, batch_norm: true, activation: relu, networks: [{network: net4, layer: 2}, {network: net8, layer: 2}]}
  - {id: F, label: 3C, distance: 3, from: [B], filters: 16, batch_norm: true, activation: relu, networks: [{network: net1, layer: 3}, {network: net5, layer: 3}]}
  - {id: G, label: 3C2P, distance: 3, from: [C], filters: 16, batch_norm: true, activation: relu, networks: [{network: net2, layer: 3}, {network: net6, layer: 3}]}
  - {id: H, label: 3C4P, distance: 3, from: [D], filters: 16, batch_norm: true, activation: relu, networks: [{network: net3, layer: 3}, {network: net7, layer: 3}]}
  - {id: I, label: 3C8P, distance: 3, from: [E], filters: 16, batch_norm: true, activation: relu, networks: [{network: net4, layer: 3}, {network: net8, layer: 3}]}
  - {id: J, label: 3C, distance: 4, from: [F], filters: 16, batch_norm: true, activation: relu, networks: [{network: net1, layer: 4}, {network: net5, layer: 4}]}
  - {id: K, label: 3C2P, distance: 4, from: [G], filters: 16, batch_norm: true, activation: relu, networks: [{network: net2, layer: 4}, {network: net6, layer: 4}]}
  - {id: L, label: 3C4P, distance: 4, from: [H], filters: 16, batch_norm: true, activation: relu, networks: [{network: net3, layer: 4}, {network: net7, layer: 4}]}
  - {id: M, label: 3C8P, distance: 4, from: [I], filters: 16, batch_norm: true, activation: relu, networks: [{network: net4, layer: 4}, {network: net8, layer: 4}]}
  - {id: N, label: 3C, distance: 5, from: [J, {id: K, unpool: repeat}, {id: L, unpool: repeat}, {id: M, unpool: repeat}], filters: 16, batch_norm: true, activation: relu, networks: [{network: net1, layer: 5}, {network: net2, layer: 5}, {network: net3, layer: 5}, {network: net4, layer: 5}]}
  - {id: O, label: 3C8P, distance: 5, from: [{id: J, pool: max}, {id: K, pool: max}, {id: L, pool: max}, M], filters: 16, batch_norm: true, activation: relu, networks: [{network: net5, layer: 5}, {network: net6, layer: 5}, {network: net7, layer: 5}, {network: net8, layer: 5}]}
  - {id: P, label: 3C, distance: 6, from: [N], filters: 16, batch_norm: true, activation: relu, networks: [{network: net1, layer: 6}, {network: net2, layer: 6}, {network: net3, layer: 6}, {network: net4, layer: 6}]}
  - {id: Q, label: 3C8P, distance: 6, from: [O], filters: 16, batch_norm: true, activation: relu, networks: [{network: net5, layer: 6}, {network: net6, layer: 6}, {network: net7, layer: 6}, {network: net8, layer: 6}]}
  - {id: R, label: 3C, distance: 7, from: [P], filters: 16, batch_norm: true, activation: relu, networks: [{network: net1, layer: 7}, {network: net2, layer: 7}, {network: net3, layer: 7}, {network: net4, layer: 7}]}
  - {id: S, label: 30F, distance: 7, from: [Q], activation: relu, dropout: 0.5, networks: [{network: net5, layer: 7}, {network: net6, layer: 7}, {network: net7, layer: 7}, {network: net8, layer: 7}]}
  - {id: T, label: 5280F, distance: 8, from: [S], activation: relu, dropout: 0.5, networks: [{network: net5, layer: 8}, {network: net6, layer: 8}, {network: net7, layer: 8}, {network: net8, layer: 8}]}
  - {id: U, label: 3C8P, distance: 9, from: [T], filters: 16, batch_norm: true, activation: relu, networks: [{network: net5, layer: 9}, {network: net6, layer: 9}, {network: net7, layer: 9}, {network: net8, layer: 9}]}
  - {id: V, label: 3C, distance: 10, from: [{id: U, unpool: repeat}], filters: 16, batch_norm: true, activation: relu, networks: [{network: net5, layer: 10}, {network: net6, layer: 10}, {network: net7, layer: 10}, {network: net8, layer: 10}]}
output: {label: 3C, from: [R, V], filters: 1, batch_norm: false, activation: sigmoid, networks: [{network: net1, layer: output}, {network: net2, layer: output}, {network: net3, layer: output}, {network: net4, layer: output}, {network: net5, layer: output}, {network: net6, layer: output}, {network: net7, layer: output}, {network: net8, layer: output}]}
