// The start page: what the game is and where each page is.

import { h } from '../dom.js';

export async function render(root) {
  document.title = 'territory';
  root.append(
    h('h1', {}, 'Guarding a territory'),
    h('p', {}, 'A two-player grid game with simultaneous moves (Lu & Schwartz, 2010): the invader tries to reach the territory, the defender tries to capture it as far from the territory as it can. The score of an episode is the invader\u2019s Manhattan distance to the territory at the end.'),
    h('ul', { class: 'cards' },
      h('li', {}, h('a', { href: '#/matches' }, 'Matches'), ' \u2014 live and recent matches, drawn as they are played, with replays.'),
      h('li', {}, h('a', { href: '#/tournaments' }, 'Tournaments'), ' \u2014 round robins between policies: standings per role, ratings, the pairwise matrix.'),
      h('li', {}, h('a', { href: '#/policies' }, 'Policies'), ' \u2014 a policy\u2019s action distribution in every cell, beside the exact Nash policy.'),
      h('li', {}, h('a', { href: '#/trainings' }, 'Trainings'), ' \u2014 learning curves as in the paper, live while a run trains.'),
      h('li', {}, h('a', { href: '#/play' }, 'Play'), ' \u2014 take a seat against a server policy and play with the keyboard.'),
    ),
    h('p', {}, 'The REST API behind these pages is described at ', h('a', { href: '/openapi.json' }, '/openapi.json'), '.'),
  );
}
