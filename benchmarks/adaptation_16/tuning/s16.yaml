method: clue_adaptive
adaptation: {strength: 16}
