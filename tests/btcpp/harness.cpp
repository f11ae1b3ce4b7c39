// Loads gebt's BehaviorTree.CPP export in the real library and ticks it (tests/test_btcpp_library.py).
//
// CompareSensor and SetCommand are registered with the ports gebt's <TreeNodesModel> declares; the sensors
// and the command live on the root blackboard (one double a sensor name; "speed" and "yaw_rate").
//
//   harness run TREE.xml       stdin: a line of sensor names, then one line of values a tick;
//                              stdout: "speed yaw_rate" after each tick (%.17g: exact doubles)
//   harness write TREE.xml M   the loaded tree as WriteTreeToXML writes it (M = 1: with metadata)
//   harness models             writeTreeNodesModelXML of the two leaf models
//   harness xsd                writeTreeXSD of the factory (builtins and the two leaf models)
//   harness builtins           the factory's builtin node IDs, one a line
// A tree the library refuses: its message on stderr, exit code 1.
#include <cstdio>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include "behaviortree_cpp/bt_factory.h"
#include "behaviortree_cpp/xml_parsing.h"

namespace
{
class CompareSensor : public BT::ConditionNode
{
public:
  using BT::ConditionNode::ConditionNode;
  static BT::PortsList providedPorts()
  {
    return { BT::InputPort<std::string>("sensor", "the sensor to compare"),
             BT::InputPort<std::string>("comparison", "'<' or '>', strict; succeeds when it holds"),
             BT::InputPort<double>("threshold", "the value the sensor is compared with") };
  }
  BT::NodeStatus tick() override
  {
    const auto sensor = getInput<std::string>("sensor").value();
    const double value = config().blackboard->get<double>(sensor);
    const double threshold = getInput<double>("threshold").value();
    const auto comparison = getInput<std::string>("comparison").value();
    if(comparison != "<" && comparison != ">")
    {
      throw BT::RuntimeError("comparison must be '<' or '>', not '", comparison, "'");
    }
    const bool holds = comparison == "<" ? value < threshold : value > threshold;
    return holds ? BT::NodeStatus::SUCCESS : BT::NodeStatus::FAILURE;
  }
};

class SetCommand : public BT::SyncActionNode
{
public:
  using BT::SyncActionNode::SyncActionNode;
  static BT::PortsList providedPorts()
  {
    return { BT::InputPort<double>("speed", "forward speed to command, m/s"),
             BT::InputPort<double>("yaw_rate", "yaw rate to command, rad/s, positive turns left") };
  }
  BT::NodeStatus tick() override
  {
    config().blackboard->set("speed", getInput<double>("speed").value());
    config().blackboard->set("yaw_rate", getInput<double>("yaw_rate").value());
    return BT::NodeStatus::SUCCESS;
  }
};

int run(BT::Tree& tree)
{
  auto blackboard = tree.rootBlackboard();
  // the command persists across ticks that run no action; it starts at (0, 0), as in gebt
  blackboard->set("speed", 0.0);
  blackboard->set("yaw_rate", 0.0);
  std::string line;
  if(!std::getline(std::cin, line))
  {
    return 0;
  }
  std::vector<std::string> names;
  std::istringstream header(line);
  for(std::string name; header >> name;)
  {
    names.push_back(name);
  }
  while(std::getline(std::cin, line))
  {
    std::istringstream values(line);
    for(const auto& name : names)
    {
      std::string text;
      if(!(values >> text))
      {
        std::cerr << "a tick line has fewer values than sensors\n";
        return 1;
      }
      blackboard->set(name, std::strtod(text.c_str(), nullptr));  // strtod: correctly rounded
    }
    tree.tickOnce();
    std::printf("%.17g %.17g\n", blackboard->get<double>("speed"),
                blackboard->get<double>("yaw_rate"));
  }
  return 0;
}
}  // namespace

int main(int argc, char** argv)
{
  const std::string command = argc > 1 ? argv[1] : "";
  BT::BehaviorTreeFactory factory;
  factory.registerNodeType<CompareSensor>("CompareSensor");
  factory.registerNodeType<SetCommand>("SetCommand");
  try
  {
    if(command == "run" && argc == 3)
    {
      auto tree = factory.createTreeFromFile(argv[2]);
      return run(tree);
    }
    if(command == "write" && argc == 4)
    {
      auto tree = factory.createTreeFromFile(argv[2]);
      std::cout << BT::WriteTreeToXML(tree, std::string(argv[3]) == "1", false) << "\n";
      return 0;
    }
    if(command == "models" && argc == 2)
    {
      std::cout << BT::writeTreeNodesModelXML(factory) << "\n";
      return 0;
    }
    if(command == "xsd" && argc == 2)
    {
      std::cout << BT::writeTreeXSD(factory) << "\n";
      return 0;
    }
    if(command == "builtins" && argc == 2)
    {
      for(const auto& id : factory.builtinNodes())
      {
        std::cout << id << "\n";
      }
      return 0;
    }
  }
  catch(const std::exception& e)
  {
    std::cerr << e.what() << "\n";
    return 1;
  }
  std::cerr << "usage: harness run TREE.xml | write TREE.xml 0|1 | models | xsd | builtins\n";
  return 2;
}
