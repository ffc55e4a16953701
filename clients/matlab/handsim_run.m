function summary = handsim_run(step, varargin)
% HANDSIM_RUN  Runs a controller written as a MATLAB/Octave function against a handsim plant.
%
%   summary = handsim_run(@step, 'Endpoint', 'tcp/127.0.0.1:7447', 'Session', 'default', ...
%                         'Id', 'controller', 'Credentials', '', 'StartTimeout', 30)
%
% STEP is called once for each state addressed to this controller:
%
%   [tau, memory, signals] = step(obs, memory, description)
%
%   obs          the state: k, time_ns, takeover, q_rad, qdot_rad_per_s (columns, one value
%                per joint, finger after finger) and the sensors the scenario allows
%                (object_position_m, object_angle_rad, ...: [] when absent)
%   memory       what step returned last time; [] at the first state and after every takeover
%                (the law's reset)
%   description  the plant's description (joint_count, joint_names, control_period_ns, ...)
%   tau          one torque per joint (N m), finite
%   signals      a struct of named scalars recorded with the run (controller.<name> columns),
%                or []
%
% 'Credentials' is the bus credentials file ('' : this user's file of the endpoint's port,
% which `handsim plant --port P` creates), or 'config:FILE' for a Zenoh config file used
% verbatim (a router, TLS). The run ends when the plant finishes it: SUMMARY then holds what
% the controller answered and ignored, and `finished` how the run ended. Anything else (the
% plant gone, a command the plant rejected, a bad torque) is an error `handsim:<status>`
% naming the problem. The bus protocol is PROTOCOL.md's; the C library does it
% (clients/c/include/handsim.h).

options = struct('Endpoint', '', 'Session', 'default', 'Id', 'controller', ...
                 'Credentials', '', 'StartTimeout', 30, 'StateTimeout', -1);
if mod(numel(varargin), 2) ~= 0
    error('handsim:usage', 'handsim_run: options come as name, value pairs');
end
for n = 1:2:numel(varargin)
    name = varargin{n};
    if ~ischar(name) || ~isfield(options, name)
        error('handsim:usage', 'handsim_run: unknown option %s (known: %s)', ...
              num2str(name), strjoin(fieldnames(options)', ', '));
    end
    options.(name) = varargin{n + 1};
end

h = handsim_mex('open', options.Endpoint, options.Session, options.Id, ...
                options.Credentials, options.StartTimeout);
closer = onCleanup(@() handsim_mex('close', h));
description = handsim_mex('describe', h);
memory = [];
while true
    [status, obs] = handsim_mex('next_state', h, options.StateTimeout);
    if ~strcmp(status, 'ok')
        break;
    end
    if obs.takeover
        memory = [];
    end
    [tau, memory, signals] = step(obs, memory, description);
    handsim_mex('send_command', h, obs.k, tau, signals);
end
summary = handsim_mex('summary', h);
summary.finished = obs;  % how the run ended, as the library says it
if ~strcmp(status, 'finished')
    error(['handsim:' status], 'handsim_run: %s', obs);
end
end
