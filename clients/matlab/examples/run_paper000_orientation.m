function run_paper000_orientation(endpoint, session, id, credentials)
% RUN_PAPER000_ORIENTATION  Paper 000's orientation law (paper000_orientation.m) as the
% controller ID of a plant on ENDPOINT (e.g. 'tcp/127.0.0.1:7447', from `handsim plant
% scenarios/paper000-fig08-09-orientation.toml --port 7447`), session SESSION, with the bus
% credentials file CREDENTIALS ('' : this user's file of the port). Prints the summary.
%
%   octave --eval "addpath('clients/matlab', 'clients/matlab/examples', MEXDIR); ...
%                  run_paper000_orientation('tcp/127.0.0.1:7447', 'default', 'controller', '')"
summary = handsim_run(@paper000_orientation, 'Endpoint', endpoint, 'Session', session, ...
                      'Id', id, 'Credentials', credentials);
fprintf('run_paper000_orientation: %s; answered %d states, %d takeovers, %d ignored\n', ...
        summary.finished, summary.answered, summary.takeovers, ...
        summary.standby_states + summary.foreign_states + summary.stale_states);
end
